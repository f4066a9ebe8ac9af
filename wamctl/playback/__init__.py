"""Playback: a learned sequential skill inside the control loop.

* :class:`SkillBlock` — a control block: observation → the skill's fast runner → the active
  MP's :class:`MPController` (attractor on the spaces the MP owns).
* :class:`PlayMode` — the mode ``wamctl play`` and ``wamctl serve`` run: hold / run / pause,
  hand commands on MP activation, hand reads for the skill's observations.
* :mod:`wamctl.playback.train` — recordings → skill file (``wamctl learn``).
"""

from wamctl.playback.controller import MPController
from wamctl.playback.mode import PlayMode
from wamctl.playback.skill_block import SkillBlock, Switch

__all__ = ["MPController", "PlayMode", "SkillBlock", "Switch"]
