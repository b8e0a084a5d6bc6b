"""Every example runs (a smoke test) and says what it should, with the viewer installed and without it.

``pip install .`` alone installs no viewer: the run "without the viz extra" hides
Meshcat, u-msgpack and matplotlib from the interpreter (a ``sitecustomize`` that
marks them unimportable) and checks the examples still finish, saying which
extra gives pictures.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXPECT = {
    "case1_force_and_weight.py": ["status: success", "posture 0", "capability along", "reads back: success"],
    "case2_weight_only.py": ["status: success", "posture 0", "capability along", "reads back: success"],
    "custom_object.py": ["status: infeasible", "two hard-finger", "status: success"],
    "planning_loop.py": ["success"],
}
#: the examples that draw a 3-D page, and its file
PAGES = {"case1_force_and_weight.py": "case1_force_and_weight.html", "case2_weight_only.py": "case2_weight_only.html"}
VIZ_MODULES = ("meshcat", "umsgpack", "matplotlib")
HIDE = "import sys\nfor _name in {names!r}:\n    sys.modules[_name] = None  # import raises ImportError\n"


def run(script: str, out: Path, hide_viz: bool) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    if hide_viz:
        site = out / "site"
        site.mkdir()
        (site / "sitecustomize.py").write_text(HIDE.format(names=VIZ_MODULES))
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(site), env.get("PYTHONPATH", "")) if p)
    return subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=out,
        env=env,
    )


def test_every_example_is_listed():
    assert {p.name for p in EXAMPLES.glob("*.py") if not p.name.startswith("_")} == set(EXPECT)


def test_the_hiding_works(tmp_path):
    """The stand-in for an install without the viz extra really hides Meshcat."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(HIDE.format(names=VIZ_MODULES))
    code = (
        "import importlib.util\ntry:\n    import meshcat\nexcept ImportError:\n"
        "    print('hidden', importlib.util.find_spec('meshcat'))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert r.stdout.strip() == "hidden None", r.stderr


#: (script, hide_viz): the first example that draws a page runs with the viewer and without it (the examples
#: share the code that draws or skips the page, examples/_common.py), the other with it; the others draw nothing,
#: so they run once, without the viewer: they need none and still say what they should
RUNS = [
    (script, hide)
    for script in sorted(EXPECT)
    for hide in (((False, True) if script == min(PAGES) else (False,)) if script in PAGES else (True,))
]


@pytest.mark.parametrize(("script", "hide_viz"), RUNS, ids=[f"{s}-{'no-viz' if h else 'viz'}" for s, h in RUNS])
def test_example_runs(script, hide_viz, tmp_path):
    r = run(script, tmp_path, hide_viz)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    for words in EXPECT[script]:
        assert words in r.stdout, r.stdout
    if script not in PAGES:
        return
    page = tmp_path / PAGES[script]
    if hide_viz:
        assert 'pip install "graspopt[viz]"' in r.stdout, r.stdout
        assert not page.exists()
    else:
        assert f"page: {page}" in r.stdout, r.stdout
        assert "new MeshCat.Viewer" in page.read_text(encoding="utf-8")
