"""The exception tree of graspopt.

Every error graspopt raises on purpose derives from :class:`GraspoptError`, so
planning code can catch one type. Each carries its context as attributes (the
field, the value, what is allowed) and says it in one line, as mink's
exceptions do::

    GraspoptError
    ├── ProblemError          a problem description is invalid (field, value, allowed)
    │   └── FileMissing       a file it names is not on this machine (path)
    ├── GripperError          a hand cannot be loaded or used
    │   ├── URDFError         missing or unparsable URDF (path)
    │   ├── FrameNotFound     unknown frame (name, valid)
    │   └── UnsupportedJoint  a joint graspopt does not model (joint)
    ├── ResultError           a result file cannot be read back (path)
    │   └── ResultUnverifiable  its problem cannot be rebuilt here (missing)
    └── SolverError           an internal solver failure, not an answer (solver, status)
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = [
    "FileMissing",
    "FrameNotFound",
    "GraspoptError",
    "GripperError",
    "ProblemError",
    "ResultError",
    "ResultUnverifiable",
    "SimulationError",
    "SolverError",
    "URDFError",
    "UnsupportedJoint",
]


class GraspoptError(Exception):
    """Root of every error raised by graspopt.

    Attributes:
        field: dotted name of the offending input (``"object.radius"``), or ``""``.
    """

    field: str = ""


class ProblemError(GraspoptError, ValueError):
    """A problem description is invalid (bad field, value or file).

    Attributes:
        field: dotted name of the offending field (``"object.radius"``), or
            ``""`` when the error concerns the whole file.
        value: the value given (``None`` when missing).
        allowed: what is allowed, when it can be listed.
    """

    def __init__(self, field: str, message: str, *, value: Any = None, allowed: Any = None) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field}: {message}" if field else message)


class FileMissing(ProblemError):
    """A file or folder a problem names is not on this machine (a mesh, a package folder).

    Attributes:
        path: the missing path.
    """

    def __init__(self, field: str, message: str, *, path: str) -> None:
        self.path = path
        super().__init__(field, message, value=path)


class GripperError(GraspoptError):
    """A gripper model cannot be loaded or used."""

    def __init__(self, message: str, *, field: str = "gripper") -> None:
        self.field = field
        super().__init__(message)


class URDFError(GripperError):
    """A URDF file is missing or cannot be parsed.

    Attributes:
        path: the file.
    """

    def __init__(self, message: str, *, path: str = "", field: str = "gripper.urdf") -> None:
        self.path = path
        super().__init__(message, field=field)


class FrameNotFound(GripperError, KeyError):
    """A frame name is not in the model; the message lists the valid names.

    Attributes:
        name: the name asked for.
        valid: the names the model has.
    """

    def __init__(self, name: str, valid: Iterable[str], field: str = "") -> None:
        self.name = name
        self.valid = sorted(valid)
        prefix = f"{field}: " if field else ""
        super().__init__(f"{prefix}frame {name!r} not found; valid frames: {', '.join(self.valid)}", field=field)

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0])


class UnsupportedJoint(GripperError):
    """The URDF uses a joint type or feature graspopt does not model.

    Attributes:
        joints: the offending joint names.
    """

    def __init__(self, message: str, *, joints: Iterable[str] = ()) -> None:
        self.joints = list(joints)
        super().__init__(message, field="gripper.urdf")


class ResultError(GraspoptError, ValueError):
    """A result file cannot be read back.

    Attributes:
        path: the file (``""`` for a mapping).
    """

    def __init__(self, message: str, *, path: str = "", field: str = "") -> None:
        self.path = path
        self.field = field
        super().__init__(message)


class ResultUnverifiable(ResultError):
    """A result file whose problem cannot be rebuilt here: it is neither refused nor verified.

    Its mesh file or a package folder is not on this machine.

    Attributes:
        missing: the missing path.
    """

    def __init__(self, message: str, *, path: str = "", field: str = "", missing: str = "") -> None:
        self.missing = missing
        super().__init__(message, path=path, field=field)


class SolverError(GraspoptError, RuntimeError):
    """An internal solver failure (not an answer about the problem).

    Attributes:
        solver: which solver.
        status: its return status.
    """

    def __init__(self, message: str, *, solver: str = "", status: str = "") -> None:
        self.solver = solver
        self.status = status
        super().__init__(message)


class SimulationError(GraspoptError):
    """A grasp cannot be simulated: MuJoCo is missing, the result has no posture, a bad protocol.

    Attributes:
        what: the input at fault (``"mujoco"``, ``"posture"``, ``"protocol"``, ``"scene"``).
    """

    def __init__(self, message: str, *, what: str = "") -> None:
        self.what = what
        super().__init__(message)
