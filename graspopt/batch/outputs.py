"""A batch's outputs: checked writable before any work, and one writer per records file.

:func:`check_output` refuses, before the first solve, a records or Parquet path
that could not be written (:func:`graspopt.model.files.check_output`, the same
rules as ``solve --json``; here an existing path must also be a regular file).

:class:`OutputLock` makes a batch the only writer of its records file for the
whole run. The lock is the sidecar ``OUT.lock`` (``results.jsonl.lock``, next to
the records file as its real path names it), held with ``fcntl.flock`` and
holding the owner's pid and host as JSON. The kernel drops a ``flock`` when its
process dies, by any death (SIGKILL, a segfault, the OOM killer), so a killed
batch never blocks the next one; an exclusive ``O_CREAT | O_EXCL`` file alone
would stay behind and had to be judged by its pid, which another process may
have been given since. The pid and host in the file only say who holds the lock,
and that a lock file still there was left by a process that died (it is taken
over with a warning). Where ``flock`` is not supported (some network file
systems), the pid decides: a live pid on this host, or any pid of another host,
holds the lock. A file naming another host is never taken over (it is deleted
by hand when no batch runs there). The lock file is removed on release, and an
acquirer checks that the file it locked is still the one at the path (a
releaser may have just removed it).
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import socket
import time
from pathlib import Path
from typing import Any

from ..model.files import OutputError
from ..model.files import check_output as check_path

__all__ = ["OutputError", "OutputLock", "OutputLocked", "check_output", "lock_path"]

log = logging.getLogger(__name__)

#: errno values of a file system that does not support ``flock``
_NO_FLOCK = {errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL}


class OutputLocked(OutputError):
    """Another batch is writing the records file.

    Attributes:
        pid: the process holding the lock (None when it has not written its name yet).
        host: its host name.
        lock_file: the lock file.
    """

    def __init__(self, field: str, path: str | Path, lock_file: Path, owner: dict[str, Any]) -> None:
        self.pid = owner.get("pid")
        self.host = str(owner.get("host", ""))
        self.lock_file = str(lock_file)
        who = f"process {self.pid} on host {self.host}" if self.pid is not None else "another process"
        reason = (
            f"{str(path)!r} is being written by {who} (lock {self.lock_file!r}); "
            "wait for that batch to end or use another --out"
        )
        if self.host and self.host != socket.gethostname():
            reason += f" (if no batch runs on {self.host}, delete the lock file)"
        super().__init__(field, path, reason)


def check_output(path: str | Path, field: str) -> Path:
    """Refuse a records or Parquet path that could not be written (:func:`graspopt.model.files.check_output`)."""
    return check_path(path, field, regular_file=True)


def lock_path(path: str | Path) -> Path:
    """The lock file of a records file: ``<its real path>.lock``."""
    real = Path(os.path.realpath(path))
    return real.with_name(real.name + ".lock")


def _alive(pid: int) -> bool:
    """True when a process ``pid`` exists on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _read_owner(fd: int) -> dict[str, Any]:
    """The owner a lock file names (``{}`` when empty or not a lock file's JSON)."""
    os.lseek(fd, 0, os.SEEK_SET)
    raw = os.read(fd, 4096)
    try:
        owner = json.loads(raw.decode())
    except (UnicodeDecodeError, ValueError):
        return {}
    if not isinstance(owner, dict) or not isinstance(owner.get("pid"), int):
        return {}
    return owner


class OutputLock:
    """The lock that makes one batch the only writer of a records file (see the module docstring).

    Args:
        path: the records file.
        field: the option named in errors (``"--out"``, ``"out"``).
    """

    def __init__(self, path: str | Path, field: str = "out") -> None:
        self.path = Path(path)
        self.field = field
        self.lock_file = lock_path(path)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """True while this object holds the lock."""
        return self._fd is not None

    def acquire(self) -> OutputLock:
        """Take the lock; itself.

        Raises:
            OutputLocked: another live process holds it.
            OutputError: the lock file cannot be created.
        """
        if self._fd is not None:
            return self
        for _ in range(5):  # a releaser may remove the file between our open and our lock
            fd = self._open()
            try:
                self._lock(fd)
                if self._still_there(fd):
                    self._claim(fd)
                    self._fd = fd
                    return self
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)
        raise OutputError(self.field, self.path, f"cannot take the lock {str(self.lock_file)!r}: it keeps changing")

    def _open(self) -> int:
        try:
            return os.open(self.lock_file, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            reason = f"cannot open or create the lock file {str(self.lock_file)!r}: {exc.strerror}"
            raise OutputError(self.field, self.path, reason) from None

    def _lock(self, fd: int) -> None:
        """``flock`` the file; where ``flock`` is not supported, judge the pid it names.

        Raises:
            OutputLocked: a live process holds it.
        """
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            owner = _read_owner(fd)
            if not owner:  # the holder has just locked it: give it the moment it needs to write its name
                time.sleep(0.05)
                owner = _read_owner(fd)
            raise OutputLocked(self.field, self.path, self.lock_file, owner) from None
        except OSError as exc:
            if exc.errno not in _NO_FLOCK:
                raise OutputError(self.field, self.path, f"cannot lock {str(self.lock_file)!r}: {exc}") from None
        owner = _read_owner(fd)  # no flock here: the pid decides (this process's own lock too)
        if owner and (owner.get("host") != socket.gethostname() or _alive(owner["pid"])):
            raise OutputLocked(self.field, self.path, self.lock_file, owner)

    def _still_there(self, fd: int) -> bool:
        """True when the path still names the file we locked (not removed by a releaser since)."""
        try:
            return os.stat(self.lock_file).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            return False

    def _claim(self, fd: int) -> None:
        """Write our name into the lock file, after a warning if it names a process that left it behind.

        Raises:
            OutputLocked: it names a process on another host (no ``flock`` may reach there).
        """
        owner, host = _read_owner(fd), socket.gethostname()
        if owner and owner.get("host") != host:
            raise OutputLocked(self.field, self.path, self.lock_file, owner)
        if owner and owner["pid"] != os.getpid():
            state = "is no longer running" if not _alive(owner["pid"]) else "holds no lock (the pid is reused)"
            log.warning(
                "%s: taking over the lock of process %s on %s, which %s", self.lock_file, owner["pid"], host, state
            )
        me = json.dumps({"pid": os.getpid(), "host": host, "path": str(self.path), "since": time.time()})
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, me.encode() + b"\n")

    def release(self) -> None:
        """Remove the lock file and drop the lock (nothing when not held)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            if self._still_there(fd):
                os.unlink(self.lock_file)
        except OSError as exc:
            log.warning("cannot remove the lock file %s: %s", self.lock_file, exc)
        finally:
            os.close(fd)

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
