"""graspopt.cache: hits, misses, stale and corrupt entries rebuilt, two writers at once, clear, off."""

from __future__ import annotations

import logging
import multiprocessing
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from graspopt import cache


@pytest.fixture
def folder(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv(cache.ENV, str(tmp_path / "c"))
    return tmp_path / "c"


class Builder:
    """A build callable that counts its calls."""

    def __init__(self, value):
        self.value = value
        self.calls = 0

    def __call__(self):
        self.calls += 1
        return self.value


def _entry(folder: Path, kind: str, key: str) -> Path:
    return folder / kind / f"{key}.pkl"


def test_the_suite_never_writes_the_users_cache():
    assert cache.enabled()
    assert "graspopt-test-cache-" in str(cache.cache_dir())


def test_the_folder_is_the_variable_else_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV, str(tmp_path))
    assert cache.cache_dir() == tmp_path
    monkeypatch.delenv(cache.ENV)
    assert cache.cache_dir().name == "graspopt" and cache.enabled()


def test_content_key_depends_on_every_part_and_the_version(monkeypatch):
    a = np.arange(6.0).reshape(2, 3)
    base = cache.content_key(a, {"x": 1, "y": [1.5, "s"]}, b"raw")
    assert len(base) == 64 and int(base, 16) >= 0
    assert cache.content_key(a.copy(), {"y": [1.5, "s"], "x": 1}, b"raw") == base  # mappings order-free
    assert cache.content_key(a.reshape(3, 2), {"x": 1, "y": [1.5, "s"]}, b"raw") != base  # shape counts
    assert cache.content_key(a.astype(np.float32), {"x": 1, "y": [1.5, "s"]}, b"raw") != base  # dtype counts
    assert cache.content_key(a, {"x": 2, "y": [1.5, "s"]}, b"raw") != base
    assert cache.content_key("ab", "c") != cache.content_key("a", "bc")  # parts are delimited
    assert cache.content_key(1) != cache.content_key("1") != cache.content_key(1.0)
    monkeypatch.setattr(cache, "__version__", "0.0.0-other")
    assert cache.content_key(a, {"x": 1, "y": [1.5, "s"]}, b"raw") != base


def test_content_key_refuses_what_it_cannot_hash():
    with pytest.raises(cache.CacheError, match="parts"):
        cache.content_key(object())


def test_miss_then_hit(folder):
    key = cache.content_key("hit")
    build = Builder({"pieces": [np.ones((4, 3))]})
    first = cache.load_or_build("coacd", key, build)
    second = cache.load_or_build("coacd", key, build)
    assert build.calls == 1
    np.testing.assert_array_equal(second["pieces"][0], first["pieces"][0])
    assert _entry(folder, "coacd", key).is_file()
    other = cache.load_or_build("coacd", cache.content_key("other"), Builder(7))
    assert other == 7


def test_an_entry_of_another_version_is_rebuilt(folder, monkeypatch, caplog):
    key = cache.content_key("stale")
    monkeypatch.setattr(cache, "__version__", "0.0.1")
    cache.load_or_build("union", key, Builder("old"))
    monkeypatch.undo()
    monkeypatch.setenv(cache.ENV, str(folder))
    build = Builder("new")
    with caplog.at_level(logging.WARNING, logger="graspopt.cache"):
        assert cache.load_or_build("union", key, build) == "new"
    assert build.calls == 1 and not caplog.records  # stale is not a warning
    assert cache.load_or_build("union", key, Builder("again")) == "new"


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:-3])


def _garbage(path: Path) -> None:
    path.write_bytes(b"\x00\xff not a cache file at all")


def _flip_payload(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[-2] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", [_truncate, _garbage, _flip_payload], ids=["truncated", "garbage", "flipped"])
def test_a_corrupt_entry_is_rebuilt_with_a_warning(folder, caplog, damage):
    key = cache.content_key("corrupt", damage.__name__)
    cache.load_or_build("coacd", key, Builder([1, 2, 3]))
    damage(_entry(folder, "coacd", key))
    build = Builder([4, 5])
    with caplog.at_level(logging.WARNING, logger="graspopt.cache"):
        assert cache.load_or_build("coacd", key, build) == [4, 5]
    assert build.calls == 1
    assert any("corrupt" in r.getMessage() for r in caplog.records)
    assert cache.load_or_build("coacd", key, Builder("no")) == [4, 5]  # the rebuilt entry is whole


def test_an_entry_under_the_wrong_key_is_not_trusted(folder, caplog):
    key_a, key_b = cache.content_key("a"), cache.content_key("b")
    cache.load_or_build("coacd", key_a, Builder("value of a"))
    _entry(folder, "coacd", key_a).rename(_entry(folder, "coacd", key_b))
    with caplog.at_level(logging.WARNING, logger="graspopt.cache"):
        assert cache.load_or_build("coacd", key_b, Builder("value of b")) == "value of b"
    assert any("corrupt" in r.getMessage() for r in caplog.records)


def test_two_threads_building_the_same_key_both_get_it(folder):
    key = cache.content_key("threads")
    value = np.arange(200_000.0)
    results: list = []

    def build():
        time.sleep(0.05)  # both threads are inside the build at once
        return value

    threads = [threading.Thread(target=lambda: results.append(cache.load_or_build("k", key, build))) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 4 and all(np.array_equal(r, value) for r in results)
    assert sorted(p.name for p in (folder / "k").iterdir()) == [f"{key}.pkl"]  # no temporary file left
    np.testing.assert_array_equal(cache.load_or_build("k", key, Builder(None)), value)


def _slow_list():
    time.sleep(0.3)  # both processes are inside the build at once
    return list(range(100_000))


def _write_in_a_process(key: str) -> None:
    value = cache.load_or_build("p", key, _slow_list)
    sys.exit(0 if value == list(range(100_000)) else 3)


def test_two_processes_building_the_same_key_leave_a_whole_entry(folder):
    key = cache.content_key("processes")
    fork = multiprocessing.get_context("fork")  # the children inherit the imported package and the folder
    procs = [fork.Process(target=_write_in_a_process, args=(key,)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=60)
    assert [p.exitcode for p in procs] == [0, 0]
    assert sorted(p.name for p in (folder / "p").iterdir()) == [f"{key}.pkl"]
    assert cache.load_or_build("p", key, Builder(None)) == list(range(100_000))


def test_clear_one_kind_or_all(folder):
    for kind, n in (("union", 2), ("coacd", 3)):
        for i in range(n):
            cache.load_or_build(kind, cache.content_key(kind, i), Builder(i))
    assert {u.kind: u.entries for u in cache.usage()} == {"union": 2, "coacd": 3}
    assert all(u.size_bytes > 0 for u in cache.usage())
    assert cache.clear("union") == 2
    assert {u.kind: u.entries for u in cache.usage()} == {"coacd": 3}
    assert cache.clear("nothing-there") == 0
    assert cache.clear() == 3
    assert cache.usage() == []
    build = Builder("rebuilt")
    cache.load_or_build("coacd", cache.content_key("coacd", 0), build)
    assert build.calls == 1


def test_a_converted_mjcf_hand_is_one_entry_counted_and_cleared(folder):
    pytest.importorskip("mujoco")
    from graspopt.hands.mjcf import load_mjcf

    xml = folder.parent / "hand.xml"
    xml.write_text(
        "<mujoco><worldbody><body name='palm'><geom size='0.01'/><body name='f'>"
        "<joint name='j' type='hinge'/><geom type='box' size='0.01 0.01 0.01'/></body></body></worldbody>"
        "<actuator><motor joint='j' ctrllimited='true' ctrlrange='-1 1'/></actuator></mujoco>"
    )
    hand = load_mjcf(xml)
    again = load_mjcf(xml)  # the same content: the same folder, written once
    assert hand.urdf_path == again.urdf_path and hand.urdf_path.parent.parent == folder / "mjcf"
    (mjcf,) = [u for u in cache.usage() if u.kind == "mjcf"]
    assert mjcf.entries == 1 and mjcf.size_bytes == hand.urdf_path.stat().st_size
    assert cache.clear("mjcf") == 1 and not hand.urdf_path.exists()


def test_clear_removes_a_dead_writers_temporary_folder_and_spares_a_live_one(folder):
    import os

    kind = folder / "compiled"
    dead, live = kind / ".tmp-dead", kind / ".tmp-live"
    for d in (dead, live):
        d.mkdir(parents=True)
        (d / "function.c").write_text("int x;")
    old = time.time() - 2 * cache.TMP_AGE_S
    os.utime(dead, (old, old))
    cache.clear()
    assert not dead.exists() and live.exists()


@pytest.mark.parametrize("off", ["off", "", "OFF"])
def test_off_builds_every_time_and_writes_nothing(tmp_path, monkeypatch, off):
    monkeypatch.setenv(cache.ENV, off)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cache.platformdirs, "user_cache_dir", lambda *a, **k: str(tmp_path / "user"))
    build = Builder(1)
    key = cache.content_key("off")
    assert cache.load_or_build("coacd", key, build) == cache.load_or_build("coacd", key, build) == 1
    assert build.calls == 2 and not cache.enabled()
    assert list(tmp_path.iterdir()) == [] and cache.clear() == 0 and cache.usage() == []


@pytest.mark.parametrize("kind", ["../up", "a/b", "", ".hidden"])
def test_a_kind_that_is_not_a_plain_name_is_refused(folder, kind):
    with pytest.raises(cache.CacheError, match="kind"):
        cache.load_or_build(kind, cache.content_key(1), Builder(1))
    with pytest.raises(cache.CacheError, match="kind"):
        cache.clear(kind)


def test_an_unwritable_folder_is_a_warning_not_an_error(tmp_path, monkeypatch, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(cache.ENV, str(blocker))
    with caplog.at_level(logging.WARNING, logger="graspopt.cache"):
        assert cache.load_or_build("coacd", cache.content_key(2), Builder(5)) == 5
    assert any("not written" in r.getMessage() for r in caplog.records)
