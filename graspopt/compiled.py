"""CasADi functions compiled to machine code in the background, kept in the cache folder, loaded by later calls.

:func:`compiled` takes a CasADi function and returns a :class:`Compiled` handle at
once. Its :attr:`~Compiled.function` is the function itself, interpreted by
CasADi's virtual machine, until the compiled library is ready, and the library's
function from then on. The library is built by a detached process (CasADi
generates the C code here; the system's C compiler, ``CC`` else ``gcc``, compiles
it at ``-O1`` with ``-ffp-contract=off``), so no solve waits for a compiler, and a
process that ends first leaves the compile to finish for the next one.

The compiled code computes the same operations in the same order as the virtual
machine (``-ffp-contract=off``: no fused multiply-adds), so its values are equal
to the last bit, and an answer does not depend on which of the two ran or when
the switch came. A library is used only after it reproduces the interpreted
function exactly at a probe input.

Nothing is compiled without a C compiler, with the cache off (:mod:`graspopt.cache`),
with ``GRASPOPT_COMPILE=off``, or for functions over :data:`MAX_INSTRUCTIONS` (a
mesh's surrogate: gcc would take minutes). An entry is a folder
``<cache>/compiled/<key>/`` holding the library and its SHA-256. The key is a
SHA-256 over the function's own serialisation (its whole expression graph:
exactly what it computes), CasADi's version, the compiler's version and flags and
the platform, so an entry is never stale: another function is another key. A
library whose checksum does not match, that does not load, or whose values differ
is removed (and compiled again by the next call), never used. A writer compiles
in a temporary folder and renames it into place, so two writers of one key both
end with a whole library.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from . import cache

__all__ = ["ENV", "FLAGS", "KIND", "MAX_INSTRUCTIONS", "Compiled", "compiled", "compiler", "entry_key", "wanted"]

log = logging.getLogger(__name__)

#: the environment variable that turns compilation off ("off", "0", "no", "false")
ENV = "GRASPOPT_COMPILE"
#: the compiler's flags (``-O1``: most of the speed at a fraction of ``-O2``'s compile time; no contraction
#: into fused multiply-adds, so the values are the virtual machine's to the last bit)
FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")
KIND = "compiled"
_LIB = "function.so"
_SUM = "function.sha256"
#: a compile longer than this is abandoned (the function stays interpreted) [s]
TIMEOUT_S = 600.0
#: larger functions stay interpreted: gcc's time grows faster than their size (4k instructions: 1 s,
#: 30k: 5 s, 260k, a mesh's surrogate: 160 s), and the speed-up shrinks (3x, 2x)
MAX_INSTRUCTIONS = 50_000

#: the detached compile: argv = [compiler, temporary folder, entry folder, timeout, *flags]
_JOB = """
import hashlib, os, shutil, subprocess, sys
cc, tmp, folder, timeout, flags = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), sys.argv[5:]
try:
    subprocess.run([cc, *flags, os.path.join(tmp, "function.c"), "-o", os.path.join(tmp, "function.so")],
                   check=True, capture_output=True, timeout=timeout)
    with open(os.path.join(tmp, "function.so"), "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    os.remove(os.path.join(tmp, "function.c"))
    with open(os.path.join(tmp, "function.sha256"), "w") as f:
        f.write(digest)
    try:
        os.rename(tmp, folder)
    except OSError:
        pass
finally:
    shutil.rmtree(tmp, ignore_errors=True)
"""


@functools.lru_cache(maxsize=1)
def compiler() -> tuple[str, str] | None:
    """The C compiler's path and its version line, or None when there is none."""
    path = shutil.which(os.environ.get("CC", "gcc"))
    if path is None:
        return None
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return path, (out.splitlines() or ["?"])[0]


def wanted() -> bool:
    """Whether functions are compiled: not turned off, the cache on, a compiler present."""
    off = os.environ.get(ENV, "").strip().lower() in ("off", "0", "no", "false")
    return not off and cache.enabled() and compiler() is not None


def entry_key(fn: ca.Function) -> str:
    """The entry key of ``fn``: its serialisation, CasADi's version, the compiler, its flags, the platform."""
    cc = compiler()
    assert cc is not None
    where = (sys.platform, platform.machine())
    return cache.content_key(KIND, fn.serialize(), ca.CasadiMeta.version(), cc[1], list(FLAGS), *where)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _probe(fn: ca.Function, ext: ca.Function) -> bool:
    """``ext`` gives ``fn``'s values exactly at a random input (NaN where NaN)."""
    rng = np.random.default_rng(0)
    args = [ca.DM(fn.sparsity_in(i), rng.uniform(-1.0, 1.0, fn.nnz_in(i))) for i in range(fn.n_in())]
    ref, got = fn.call(args), ext.call(args)
    return all(
        np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)
        for a, b in zip(ref, got, strict=True)
    )


class Compiled:
    """A function and, once its library is ready, the same function compiled (see the module docstring).

    Attributes:
        interpreted: the function as given (CasADi's virtual machine).
        folder: its cache entry (None when it is not compiled: no compiler, cache off, too big).
    """

    def __init__(self, fn: ca.Function, folder: Path | None) -> None:
        self.interpreted = fn
        self.folder = folder
        self._ext: ca.Function | None = None
        self._job: subprocess.Popen[bytes] | None = None
        self._tries = 0
        if folder is not None:
            self._poll()

    @property
    def function(self) -> ca.Function:
        """The compiled function when its library is ready, else the interpreted one (the same values)."""
        if self._ext is None and self.folder is not None:
            self._poll()
        return self._ext if self._ext is not None else self.interpreted

    @property
    def is_compiled(self) -> bool:
        """Whether :attr:`function` is the compiled one now."""
        return self.function is not self.interpreted

    def wait(self) -> bool:
        """Wait for a compile under way (if this process started one); whether the function is compiled now."""
        if self._job is not None:
            self._job.wait(timeout=TIMEOUT_S + 60.0)
        return self.is_compiled

    def _poll(self) -> None:
        """Load the library if it is there; else start (or go on waiting for) a compile, twice at most."""
        assert self.folder is not None
        if (self.folder / _SUM).exists():
            self._ext = self._load()
            if self._ext is not None:
                return
        if self._job is not None and self._job.poll() is None:
            return  # our compile is under way
        self._job = self._start() if self._tries < 2 else None
        if self._job is None:
            self.folder = None  # given up: interpreted for good in this process

    def _load(self) -> ca.Function | None:
        """The entry's function if it is whole and gives the interpreted values, else None (entry removed)."""
        assert self.folder is not None
        lib, checksum = self.folder / _LIB, self.folder / _SUM
        try:
            if checksum.read_text().strip() == _digest(lib):
                ext = ca.external(self.interpreted.name(), str(lib))
                if _probe(self.interpreted, ext):
                    return ext
        except (OSError, RuntimeError) as exc:
            log.debug("compiled entry %s unreadable (%s)", self.folder.name, exc)
        log.warning("compiled entry %s is damaged or wrong: removed, compiled again", self.folder.name)
        shutil.rmtree(self.folder, ignore_errors=True)
        return None

    def _start(self) -> subprocess.Popen[bytes] | None:
        """Generate the C code and start the detached compile (None when it cannot start)."""
        assert self.folder is not None
        cc = compiler()
        if cc is None:
            return None
        self._tries += 1
        try:
            self.folder.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=self.folder.parent))
            gen = ca.CodeGenerator("function.c", {"with_header": False})
            gen.add(self.interpreted)
            (tmp / "function.c").write_text(gen.dump())
            argv = [sys.executable, "-c", _JOB, cc[0], str(tmp), str(self.folder), str(TIMEOUT_S), *FLAGS]
            log.debug("compiling %s in the background (%s)", self.interpreted.name(), self.folder.name)
            return subprocess.Popen(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        except (OSError, RuntimeError) as exc:
            log.warning("could not compile %s (%s): interpreted", self.interpreted.name(), exc)
            return None


def compiled(fn: ca.Function) -> Compiled:
    """``fn`` with its compiled library, loaded from the cache folder or compiled in the background.

    Args:
        fn: a CasADi function (SX or MX, no free variables).

    Returns:
        The handle: :attr:`Compiled.function` is what to call.
    """
    if not wanted():
        return Compiled(fn, None)
    size = fn.n_instructions()
    if size > MAX_INSTRUCTIONS:
        log.debug("%s has %d instructions, over %d: interpreted", fn.name(), size, MAX_INSTRUCTIONS)
        return Compiled(fn, None)
    return Compiled(fn, cache.folder_entry(KIND, entry_key(fn)))
