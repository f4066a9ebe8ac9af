"""Learning movement-primitive attractor goals and sequential skills from kinesthetic
demonstrations (Manschitz, Kober, Gienger, Peters, RAS 2015). No robot or bus knowledge.

Modules: :mod:`~learning.goals` (eqs. 1-10), :mod:`~learning.features` (eqs. 12-13),
:mod:`~learning.graph` (local / global / fully connected sequence graphs),
:mod:`~learning.transitions` (per-node classifiers and fast inference),
:mod:`~learning.skill` (``Skill``, ``SkillRunner``), :mod:`~learning.demonstration` (data model),
:mod:`~learning.datasets` (external data loaders), :mod:`~learning.io` (save/load),
:mod:`~learning.synthetic` (synthetic attractor demonstrations), :mod:`~learning.errors`.
"""

from .demonstration import Demonstration, MovementPrimitive, MPLibrary, Segment
from .graph import SequenceGraph, full_graph, global_graph, local_graph
from .io import load_skill, save_skill
from .skill import Skill, SkillRunner

__all__ = [
    "Demonstration",
    "MPLibrary",
    "MovementPrimitive",
    "Segment",
    "SequenceGraph",
    "Skill",
    "SkillRunner",
    "full_graph",
    "global_graph",
    "load_skill",
    "local_graph",
    "save_skill",
]
