"""The simulated end-to-end demo (``wamctl demo``): teach by pushing → learn → play.

See :mod:`wamctl.demo.pipeline`.
"""

from wamctl.demo.pipeline import DemoOptions, library_path, run_demo

__all__ = ["DemoOptions", "library_path", "run_demo"]
