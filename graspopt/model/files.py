"""Files graspopt writes: an output path checked writable before any work.

:func:`check_output` refuses, before the first solve, an output path that
could not be written: an empty path, its folder missing or not a folder, the
path a folder, an existing file without a write bit (refused also for root,
who could write it anyway), a folder where no file can be created. An existing
device such as ``/dev/null`` is fine when writable. The command line's ``solve
--json`` and ``--html`` use it, and a batch's ``--out`` and ``--parquet``
(records are appended to and read back: ``regular_file=True`` refuses a device).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import ProblemError

__all__ = ["OutputError", "check_output"]


class OutputError(ProblemError):
    """An output path cannot be written (checked before any work).

    Attributes:
        field: the option or argument (``"--json"``, ``"--html"``, ``"--out"``).
        path: the output path as given.
        reason: what is wrong with it.
    """

    def __init__(self, field: str, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(field, reason, value=self.path)

    def for_field(self, field: str) -> OutputError:
        """The same error naming another field (the command line's ``--out`` for the API's ``out``)."""
        other = type(self).__new__(type(self))
        other.__dict__.update(self.__dict__)
        other.field = field
        other.args = (f"{field}: {self.reason}",)
        return other


def check_output(path: str | Path, field: str, *, regular_file: bool = False) -> Path:
    """Refuse an output path that could not be written; the path.

    Args:
        path: the file to be written (it may exist: it is then replaced or appended to).
        field: the option named in the error (``"--json"``).
        regular_file: an existing path must be a regular file (not a device such as ``/dev/null``).

    Raises:
        OutputError: the path is empty, its folder is missing or not a folder, the path is a
            folder, the file or its folder cannot be written.
    """
    if str(path) == "":
        raise OutputError(field, path, "expected a file path, got an empty one")
    p = Path(path)
    folder = Path(os.path.abspath(p)).parent
    if not folder.exists():
        raise OutputError(field, path, f"cannot write {str(p)!r}: folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise OutputError(field, path, f"cannot write {str(p)!r}: {str(folder)!r} is not a folder")
    if p.is_dir():
        raise OutputError(field, path, f"{str(p)!r} is a folder, not a file")
    if p.exists():
        mode = p.stat().st_mode
        if regular_file and not stat.S_ISREG(mode):
            raise OutputError(field, path, f"{str(p)!r} is not a regular file")
        if not mode & 0o222 or not os.access(p, os.W_OK):
            raise OutputError(field, path, f"{str(p)!r} is read-only (make it writable or choose another path)")
    elif not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(field, path, f"cannot write {str(p)!r}: folder {str(folder)!r} is not writable")
    return p
