"""The reliability suite reuses the emulator fixtures of ``tests/emu`` (``sim_server``,
``robot_on``, ``dyn``, ``host``) and adds helpers to inspect the simulated arm."""

from __future__ import annotations

from tests.emu.conftest import dyn, host, robot_on, sim_server  # noqa: F401 - fixtures
