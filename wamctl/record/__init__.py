"""Recordings of teach sessions: MCAP files written off the control thread, read back as arrays.

* :class:`RecordingWriter` (:mod:`wamctl.record.writer`): called from the control loop;
  a writer process writes the file (crash-safe: unchunked records, flushed every block).
* :func:`read_recording`, :func:`recording_info` (:mod:`wamctl.record.reader`): stream
  reading, works on a torn file (``truncated=True``).
* :func:`load_demonstration` (:mod:`wamctl.record.demonstration`): one ``start`` … ``stop``
  span as a :class:`learning.Demonstration`.
* :mod:`wamctl.record.topics`: topic names and JSON Schemas; :mod:`wamctl.record.tf` the
  optional ``/tf`` for Foxglove's 3D panel.

Imports are lazy so that the writer process (``python -m wamctl.record._worker``) loads only
numpy and mcap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = [
    "Recording",
    "RecordingWriter",
    "load_demonstration",
    "read_recording",
    "recording_info",
]

_WHERE = {
    "RecordingWriter": "wamctl.record.writer",
    "Recording": "wamctl.record.reader",
    "read_recording": "wamctl.record.reader",
    "recording_info": "wamctl.record.reader",
    "load_demonstration": "wamctl.record.demonstration",
}

if TYPE_CHECKING:  # pragma: no cover
    from wamctl.record.demonstration import load_demonstration
    from wamctl.record.reader import Recording, read_recording, recording_info
    from wamctl.record.writer import RecordingWriter


def __getattr__(name: str) -> Any:
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'wamctl.record' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(mod), name)
