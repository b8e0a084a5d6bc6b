"""Shared by the example scripts: where they write their output."""

from __future__ import annotations

import argparse
from pathlib import Path

HERE = Path(__file__).parent


def output_dir(description: str) -> Path:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=HERE / "out", help="folder for the result files")
    out: Path = parser.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    return out
