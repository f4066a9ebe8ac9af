"""Exceptions of the ``learning`` package.

Every error raised on bad input is a subclass of a builtin, so callers may catch either the
specific class or the builtin:

::

    LearningError                      base of everything below (Exception)
    ├── LearningValueError (ValueError)   bad shapes, non-finite values, inconsistent inputs
    │   ├── DemonstrationError            a demonstration or MP library is malformed
    │   ├── DatasetError                  an external data file is missing or malformed
    │   ├── GraphError                    a sequence graph cannot be built or queried
    │   └── SkillFileError                a skill file is corrupted, foreign or of unknown version
    ├── LearningTypeError (TypeError)     an argument of the wrong type
    └── NotFittedError (ValueError, AttributeError)
                                          a learned attribute was used before ``fit``
"""

from __future__ import annotations

__all__ = [
    "DatasetError",
    "DemonstrationError",
    "GraphError",
    "LearningError",
    "LearningTypeError",
    "LearningValueError",
    "NotFittedError",
    "SkillFileError",
]


class LearningError(Exception):
    """Base class of all errors raised by :mod:`learning`."""


class LearningValueError(LearningError, ValueError):
    """An argument has the right type but a bad value (shape, range, consistency)."""


class LearningTypeError(LearningError, TypeError):
    """An argument has the wrong type."""


class DemonstrationError(LearningValueError):
    """A demonstration or a movement-primitive library is malformed."""


class DatasetError(LearningValueError):
    """An external data file is missing or does not have the documented layout."""


class GraphError(LearningValueError):
    """A sequence graph cannot be built from the given sequences, or a query is invalid."""


class SkillFileError(LearningValueError):
    """A saved skill file is corrupted, was written by something else, or has an unknown version."""


class NotFittedError(LearningValueError, AttributeError):
    """A fitted attribute or method was used before ``fit``."""
