"""One cache folder for what is costly per mesh (the union, the smooth model, CoACD's pieces).

An entry is a pickled value in ``<cache_dir>/<kind>/<key>.pkl``. Keys come from
:func:`content_key`: a SHA-256 over the content (a mesh's vertex and face bytes,
the settings that shape the value) and graspopt's version, so an entry written by
another version is never read. Each file starts with a header line naming its
kind, key, graspopt version, payload size and the payload's SHA-256; an entry whose
header or checksum does not match, or whose payload does not unpickle, is logged
as a warning and rebuilt, never trusted. Entries are written to a temporary file in
the same folder and moved into place with :func:`os.replace`, so two writers of the
same key at once (threads or processes) both get the value and leave a whole file.

The folder is ``GRASPOPT_CACHE_DIR`` when set, else platformdirs' user cache folder
(``~/.cache/graspopt`` on Linux); ``GRASPOPT_CACHE_DIR=off`` (or empty) turns the
cache off: every :func:`load_or_build` builds. The checksum guards against torn or
damaged files, not against someone who can write to the folder (it holds pickles:
keep it the user's own).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle
import re
import shutil
import struct
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import platformdirs

from . import __version__
from .errors import GraspoptError

__all__ = [
    "CacheError",
    "KindUsage",
    "cache_dir",
    "clear",
    "content_key",
    "enabled",
    "folder_entry",
    "load_or_build",
    "usage",
]

log = logging.getLogger(__name__)

T = TypeVar("T")

#: the environment variable naming the folder ("off" or empty: no cache)
ENV = "GRASPOPT_CACHE_DIR"
_OFF = ("", "off")
_MAGIC = b"graspopt-cache 1\n"
_SUFFIX = ".pkl"
#: a temporary file or folder older than this is a dead writer's, removed by clear() [s]
TMP_AGE_S = 600.0
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,127}")
#: a folder entry of a kind (files that belong together, e.g. a converted MJCF hand: :mod:`graspopt.hands.mjcf`)
_DIR_ENTRY = re.compile(r"[0-9a-f]{32}")


class CacheError(GraspoptError):
    """A cache call with a bad argument (a kind or key that is not a plain name, a part that cannot be hashed).

    Attributes:
        field: the argument at fault (``"kind"``, ``"key"``, ``"parts"``).
        detail: what is wrong with it.
    """

    def __init__(self, message: str, *, field: str) -> None:
        self.field = field
        self.detail = message
        super().__init__(f"{field}: {message}")


def enabled() -> bool:
    """Whether the cache is on (``GRASPOPT_CACHE_DIR`` is not ``"off"`` or empty)."""
    value = os.environ.get(ENV)
    return value is None or value.strip().lower() not in _OFF


def cache_dir() -> Path:
    """The cache folder: ``GRASPOPT_CACHE_DIR`` if set, else the user cache folder / ``graspopt``.

    When the cache is off (see :func:`enabled`) this is the folder it would use without the variable.
    """
    value = os.environ.get(ENV)
    if value is not None and value.strip().lower() not in _OFF:
        return Path(value).expanduser()
    return Path(platformdirs.user_cache_dir("graspopt", appauthor=False))


def _feed(h: Any, part: object) -> None:
    """Feed ``part`` to the hash ``h``, tagged by type and length so distinct parts never collide."""

    def put(tag: bytes, data: bytes) -> None:
        h.update(tag + struct.pack("<Q", len(data)) + data)

    if part is None:
        put(b"N", b"")
    elif isinstance(part, bool):
        put(b"B", b"1" if part else b"0")
    elif isinstance(part, int):
        put(b"I", str(part).encode())
    elif isinstance(part, float):
        put(b"F", part.hex().encode())
    elif isinstance(part, str):
        put(b"S", part.encode("utf-8"))
    elif isinstance(part, (bytes, bytearray, memoryview)):
        put(b"Y", bytes(part))
    elif isinstance(part, (np.ndarray, np.generic)):
        a = np.ascontiguousarray(part)
        put(b"A", f"{a.dtype.str}{a.shape}".encode())
        put(b"D", a.tobytes())
    elif isinstance(part, Mapping):
        items = sorted((content_key(k), v) for k, v in part.items())
        put(b"M", str(len(items)).encode())
        for k, v in items:
            put(b"K", k.encode())
            _feed(h, v)
    elif isinstance(part, (list, tuple)):
        put(b"L", str(len(part)).encode())
        for p in part:
            _feed(h, p)
    else:
        raise CacheError(f"cannot hash a {type(part).__name__} into a cache key", field="parts")


def content_key(*parts: object) -> str:
    """A SHA-256 hex key over ``parts`` and graspopt's version.

    Args:
        *parts: bytes, str, numbers, None, numpy arrays (dtype, shape and bytes), mappings
            (order-free) and lists/tuples of these.

    Returns:
        64 hex digits; equal parts under the same graspopt version give the same key.

    Raises:
        CacheError: a part of another type.
    """
    h = hashlib.sha256()
    _feed(h, ("graspopt", __version__))
    _feed(h, list(parts))
    return h.hexdigest()


def _check_name(value: str, field: str) -> None:
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise CacheError(f"{value!r} is not a plain name (letters, digits, '_' or '-')", field=field)


def folder_entry(kind: str, key: str) -> Path:
    """Where a folder entry of ``kind`` (files that belong together) lives: ``<cache>/<kind>/<key[:32]>``.

    Counted by :func:`usage` and removed by :func:`clear` like a file entry; ``key`` is a
    :func:`content_key` (64 hex digits, of which the folder keeps 32).
    """
    _check_name(kind, "kind")
    if not _DIR_ENTRY.fullmatch(key[:32]):
        raise CacheError(f"{key!r} is not a content key", field="key")
    return cache_dir() / kind / key[:32]


def _entry(kind: str, key: str) -> Path:
    _check_name(kind, "kind")
    _check_name(key, "key")
    return cache_dir() / kind / f"{key}{_SUFFIX}"


def _header_problem(data: bytes, kind: str, key: str) -> tuple[str, dict[str, Any], bytes]:
    """(what is wrong with the entry's header or checksum, or "", the header, the payload)."""
    if not data.startswith(_MAGIC) or b"\n" not in data[len(_MAGIC) :]:
        return "not a graspopt cache file", {}, b""
    end = data.index(b"\n", len(_MAGIC))
    try:
        head = json.loads(data[len(_MAGIC) : end])
    except (UnicodeDecodeError, json.JSONDecodeError):
        return "an unreadable header", {}, b""
    if not isinstance(head, dict):
        return "an unreadable header", {}, b""
    payload = data[end + 1 :]
    if head.get("version") == __version__ and (head.get("kind") != kind or head.get("key") != key):
        return f"it holds {head.get('kind')}/{head.get('key')}", head, payload
    if head.get("size") != len(payload) or head.get("sha256") != hashlib.sha256(payload).hexdigest():
        return "its checksum does not match (truncated or damaged)", head, payload
    return "", head, payload


def _read(path: Path, kind: str, key: str) -> tuple[bool, Any]:
    """(found, value) of the entry at ``path``; a damaged or stale entry is (False, None)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return False, None
    except OSError as exc:
        log.warning("cache entry %s unreadable (%s): rebuilding it", path, exc)
        return False, None
    problem, head, payload = _header_problem(data, kind, key)
    if not problem and head.get("version") != __version__:
        log.debug("cache entry %s is from graspopt %s: rebuilding it", path, head.get("version"))
        return False, None
    if not problem:
        try:
            return True, pickle.loads(payload)
        except Exception as exc:  # a payload that does not unpickle (a class moved, a damaged file): never trusted
            problem = f"its value does not unpickle: {exc or type(exc).__name__}"
    log.warning("cache entry %s is corrupt (%s): rebuilding it", path, problem)
    return False, None


def _write(path: Path, kind: str, key: str, value: object) -> None:
    """Write the entry atomically (a temporary file in the same folder, then os.replace); failures are warnings."""
    try:
        payload = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # a value that does not pickle is returned, not cached
        log.warning("cache %s: the value does not pickle (%s): not cached", kind, exc)
        return
    head = {
        "kind": kind,
        "key": key,
        "version": __version__,
        "size": len(payload),
        "sha256": hashlib.sha256(payload).hexdigest(),
    }
    tmp = ""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=_SUFFIX, dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(_MAGIC + json.dumps(head, sort_keys=True).encode() + b"\n")
            f.write(payload)
        os.replace(tmp, path)
        tmp = ""
    except OSError as exc:
        log.warning("cache entry %s not written (%s)", path, exc)
    finally:
        if tmp:
            Path(tmp).unlink(missing_ok=True)


def load_or_build(kind: str, key: str, build: Callable[[], T]) -> T:
    """The cached value of ``(kind, key)``, or ``build()`` stored under it.

    Args:
        kind: the entry's folder (``"union"``, ``"coacd"``, ``"simplified"``...): a plain name.
        key: the entry's name, usually :func:`content_key` of what the value depends on.
        build: makes the value (called on a miss, a stale or corrupt entry, or with the cache off).

    Returns:
        The value (pickled into the cache on a miss; a write failure is a warning, not an error).

    Raises:
        CacheError: ``kind`` or ``key`` is not a plain name.
    """
    path = _entry(kind, key)
    if not enabled():
        return build()
    found, value = _read(path, kind, key)
    if found:
        log.debug("cache hit %s/%s", kind, key[:12])
        return value
    log.debug("cache miss %s/%s: building", kind, key[:12])
    value = build()
    _write(path, kind, key, value)
    return value


def _kinds(kind: str | None) -> list[Path]:
    root = cache_dir()
    if kind is not None:
        _check_name(kind, "kind")
        return [root / kind]
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and _NAME.fullmatch(p.name))


def clear(kind: str | None = None) -> int:
    """Remove the cache's entries, of one kind or all.

    Args:
        kind: the kind to clear (``None``: every kind).

    Returns:
        The number of entries removed (a dead writer's temporary files and folders are removed too, not counted).

    Raises:
        CacheError: ``kind`` is not a plain name.
    """
    folders = _kinds(kind)
    if not enabled():
        return 0
    removed = 0
    for folder in folders:
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            tmp = path.name.startswith(".tmp-")
            if tmp and time.time() - path.stat().st_mtime < TMP_AGE_S:
                continue  # a writer at work (older: a dead writer's, removed)
            if path.is_dir():
                if tmp or _DIR_ENTRY.fullmatch(path.name):  # a folder entry (an MJCF hand, a library)
                    shutil.rmtree(path, ignore_errors=True)
                    removed += not tmp and not path.exists()
                continue
            if not (path.is_file() and path.name.endswith(_SUFFIX)):
                continue
            try:
                path.unlink()
            except OSError as exc:
                log.warning("cache entry %s not removed (%s)", path, exc)
                continue
            removed += not path.name.startswith(".tmp-")
        try:
            folder.rmdir()
        except OSError:
            pass  # not empty (a file that is not ours, a concurrent writer)
    return removed


@dataclass(frozen=True)
class KindUsage:
    """One kind's share of the cache.

    Attributes:
        kind: the folder name.
        entries: the number of entries.
        size_bytes: their total size in [bytes].
    """

    kind: str
    entries: int
    size_bytes: int


def usage() -> list[KindUsage]:
    """The entries and bytes of each kind in the cache folder (empty when off or absent)."""
    if not enabled():
        return []
    out = []
    for folder in _kinds(None):
        files = [p for p in folder.iterdir() if p.is_file() and p.name.endswith(_SUFFIX) and p.name[0] != "."]
        dirs = [p for p in folder.iterdir() if p.is_dir() and _DIR_ENTRY.fullmatch(p.name)]
        size = sum(p.stat().st_size for p in files) + sum(f.stat().st_size for d in dirs for f in d.rglob("*"))
        out.append(KindUsage(folder.name, len(files) + len(dirs), size))
    return out
