"""Playback: run a learned sequential skill inside the control loop.

:class:`SkillBlock` is a control block (``update(state) -> command``): each tick it builds
the skill's observation from the robot state, asks the skill's fast runner which MP is
active, and runs that MP's task-space attractor towards its learned goal.
"""

from wamctl.playback.skill_block import SkillBlock, Switch

__all__ = ["SkillBlock", "Switch"]
