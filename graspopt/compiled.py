"""CasADi functions compiled to machine code once, kept in the cache folder, loaded by every later process.

:func:`compiled` takes a CasADi function and returns the same function as compiled C
(CasADi's code generation, the system's C compiler at ``-O1``), or the function
itself, interpreted, where it cannot: no C compiler (``CC``, else ``gcc``), the cache
off (:mod:`graspopt.cache`), ``GRASPOPT_COMPILE=off``, or a compile that fails. The
second value says which it is.

Functions over :data:`MAX_INSTRUCTIONS` stay interpreted (a mesh's surrogate: gcc
would take minutes). An entry is a folder ``<cache>/compiled/<key>/`` holding the library and its
SHA-256. The key is a SHA-256 over the function's own serialisation (its whole
expression graph: exactly what it computes), CasADi's version, the compiler's
version and flags and the platform, so an entry is never stale: another function
is another key. A library whose checksum does not match, that does not load, or
that does not reproduce the interpreted function on a probe input is removed and
compiled again once, never used. A writer compiles in a temporary folder and
renames it into place, so two writers of one key both end with a whole library.

Compiled code computes the same operations in the same order as CasADi's virtual
machine: on x86-64 at ``-O1`` its values are equal to the last bit (the probe allows
1e-9 relative, for compilers that fuse multiply-adds).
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

from . import cache, console

__all__ = ["ENV", "FLAGS", "KIND", "MAX_INSTRUCTIONS", "compiled", "compiler", "entry_key", "wanted"]

log = logging.getLogger(__name__)

#: the environment variable that turns compilation off ("off", "0", "no", "false")
ENV = "GRASPOPT_COMPILE"
#: the compiler's flags (``-O1``: most of the speed at a fraction of ``-O2``'s compile time)
FLAGS = ("-O1", "-shared", "-fPIC")
KIND = "compiled"
_LIB = "function.so"
_SUM = "function.sha256"
#: a compile longer than this is abandoned (the function stays interpreted) [s]
TIMEOUT_S = 600.0
#: larger functions stay interpreted: gcc's time grows faster than their size (4k instructions: 0.7 s,
#: 30k: 4 s, 260k, a mesh's surrogate: 160 s), and the speed-up shrinks (4x, 2x)
MAX_INSTRUCTIONS = 50_000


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


def _compile(fn: ca.Function, folder: Path) -> None:
    """Generate ``fn``'s C code and compile it into ``folder`` (made whole by a rename)."""
    cc = compiler()
    assert cc is not None
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=folder.parent))
    try:
        source = tmp / "function.c"
        gen = ca.CodeGenerator(source.name, {"with_header": False})
        gen.add(fn)
        code = gen.dump()
        source.write_text(code)
        with console.phase(log, f"compiling {fn.name()} ({len(code) / 1e6:.1f} MB of C, once per machine)"):
            subprocess.run(
                [cc[0], *FLAGS, str(source), "-o", str(tmp / _LIB)],
                check=True,
                capture_output=True,
                timeout=TIMEOUT_S,
            )
        (tmp / _SUM).write_text(_digest(tmp / _LIB))
        source.unlink()
        try:
            tmp.rename(folder)
        except OSError:  # another writer put it there first: theirs is as good
            pass
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _probe(fn: ca.Function, ext: ca.Function) -> bool:
    """``ext`` reproduces ``fn`` at a random input (1e-9 relative, NaN where NaN)."""
    rng = np.random.default_rng(0)
    args = [ca.DM(fn.sparsity_in(i), rng.uniform(-1.0, 1.0, fn.nnz_in(i))) for i in range(fn.n_in())]
    ref, got = fn.call(args), ext.call(args)
    return all(
        np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-9, atol=1e-12, equal_nan=True)
        for a, b in zip(ref, got, strict=True)
    )


def _load(fn: ca.Function, folder: Path) -> ca.Function | None:
    """The entry's function if it is whole and right, else None (and the entry removed)."""
    lib, checksum = folder / _LIB, folder / _SUM
    try:
        if checksum.read_text().strip() == _digest(lib):
            ext = ca.external(fn.name(), str(lib))
            if _probe(fn, ext):
                return ext
    except (OSError, RuntimeError) as exc:
        log.debug("compiled entry %s unreadable (%s)", folder.name, exc)
    log.warning("compiled entry %s is damaged or wrong: compiled again", folder.name)
    shutil.rmtree(folder, ignore_errors=True)
    return None


def compiled(fn: ca.Function) -> tuple[ca.Function, bool]:
    """``fn`` as compiled code (from the cache folder, compiled on a miss), or ``fn`` itself.

    Args:
        fn: a CasADi function (SX or MX, no free variables).

    Returns:
        The function to call and whether it is compiled.
    """
    if not wanted():
        return fn, False
    try:
        size = fn.n_instructions()
    except RuntimeError:  # not an SX function: its size is not known
        size = MAX_INSTRUCTIONS + 1
    if size > MAX_INSTRUCTIONS:
        log.debug("%s has %d instructions, over %d: interpreted", fn.name(), size, MAX_INSTRUCTIONS)
        return fn, False
    folder = cache.cache_dir() / KIND / entry_key(fn)[:32]
    for _ in range(2):
        if not (folder / _SUM).exists():
            try:
                _compile(fn, folder)
            except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
                detail = getattr(exc, "stderr", b"") or b""
                log.warning(
                    "could not compile %s (%s%s): interpreted", fn.name(), exc, detail[-300:].decode(errors="replace")
                )
                return fn, False
        ext = _load(fn, folder)
        if ext is not None:
            return ext, True
    return fn, False
