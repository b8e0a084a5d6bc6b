"""The README's Python snippet runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_opens_with_the_two_commands():
    text = README.read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S)
    assert block is not None
    lines = block.group(1).strip().splitlines()
    assert lines[0] == "pip install . && graspopt demo"
    ci = (README.parent / ".ci" / "run").read_text()
    assert lines[1] in ci.splitlines()


def test_python_snippet_runs(capsys):
    code = re.search(r"```python\n(.*?)```", README.read_text(), re.S)
    assert code is not None
    exec(compile(code.group(1), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert out.startswith("success")


def _command_block(text: str, heading: str) -> str:
    """The first fenced block after ``heading``."""
    tail = text.split(heading, 1)[1]
    block = re.search(r"```\w*\n(.*?)```", tail, re.S)
    assert block is not None, heading
    return block.group(1)


@pytest.mark.parametrize("doc, heading", [("README.md", "## Command line"), ("docs/INTERFACE.md", "## Command line")])
def test_command_blocks_list_every_command_and_flag(doc, heading):
    """The docs' command-line blocks name every sub-command and every one of its long flags."""
    import argparse

    from graspopt import cli

    block = _command_block((README.parent / doc).read_text(), heading)
    sub = next(a for a in cli._parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, parser in sub.choices.items():
        lines = [ln for ln in block.splitlines() if ln.startswith(f"graspopt {name}")]
        if not lines:
            missing.append(name)
            continue
        start = block.index(lines[0])
        nxt = re.search(r"\ngraspopt ", block[start + 1 :])
        usage = block[start : start + 1 + nxt.start()] if nxt else block[start:]
        for action in parser._actions:
            flags = [o for o in action.option_strings if o not in ("-h", "--help")]
            if flags and not any(re.search(re.escape(o) + r"(?![\w-])", usage) for o in flags):
                missing.append(f"{name} {flags[-1]}")
    assert not missing, f"{doc} lacks: {missing}"


def _row(text: str, label: str) -> list[str]:
    """The cells after ``label`` in the README's case-study table."""
    line = next(ln for ln in text.splitlines() if ln.startswith(f"| {label}"))
    return [c.strip() for c in line.strip("|").split("|")[1:]]


def test_case_study_table_is_what_the_solver_gives(case_results):
    """The README's case-study figures are today's answers (to the digits the table prints)."""
    text = README.read_text()
    cases = ("case1_force_and_weight", "case2_weight_only")
    objective = _row(text, "sum of squared forces [N^2]")
    torque = _row(text, "max joint torque [N m]")
    for k, name in enumerate(cases):
        res = case_results[name][0]
        assert float(objective[k]) == pytest.approx(res.contacts.objective, abs=6e-4)
        assert float(torque[k]) == pytest.approx(res.postures[0].max_abs_torque, abs=6e-5)
