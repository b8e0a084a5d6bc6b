"""The exception tree of graspopt.

Every error graspopt raises on purpose derives from :class:`GraspoptError`, so
planning code can catch one type. Messages name the field, the value and what
is allowed, in one line.
"""

from __future__ import annotations

from collections.abc import Iterable


class GraspoptError(Exception):
    """Root of every error raised by graspopt."""


class ProblemError(GraspoptError, ValueError):
    """A problem description is invalid (bad field, value or file).

    Attributes:
        field: dotted name of the offending field (``"object.radius"``), or
            ``""`` when the error concerns the whole file.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}" if field else message)


class GripperError(GraspoptError):
    """A gripper model cannot be loaded or used."""


class URDFError(GripperError):
    """A URDF file is missing or cannot be parsed."""


class FrameNotFound(GripperError, KeyError):
    """A frame name is not in the model; the message lists the valid names."""

    def __init__(self, name: str, valid: Iterable[str], field: str = "") -> None:
        self.name = name
        self.valid = sorted(valid)
        prefix = f"{field}: " if field else ""
        super().__init__(f"{prefix}frame {name!r} not found; valid frames: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0])


class UnsupportedJoint(GripperError):
    """The URDF uses a joint type or feature graspopt does not model."""


class SolverError(GraspoptError, RuntimeError):
    """An internal solver failure (not an answer about the problem)."""
