"""The object's displacement over time in a simulation (matplotlib, the ``viz`` extra)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .protocols import HOLD_DISPLACEMENT_M
from .simulate import SimReport

__all__ = ["plot_displacement"]


def plot_displacement(report: SimReport, path: str | Path, title: str = "") -> Path:
    """One line per trial: the centre of mass's displacement [mm] against time [s], the 5 mm bound dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig: Any = plt.figure(figsize=(6.0, 3.6), dpi=110)
    ax = fig.add_subplot()
    for t in report.trials:
        ax.plot(t.times_s, 1e3 * t.displacement_m, label=f"{t.name} ({'holds' if t.held else 'falls'})")
    ax.axhline(1e3 * HOLD_DISPLACEMENT_M, color="k", linestyle="--", linewidth=0.8, label="5 mm")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("displacement [mm]")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_title(title or f"posture {report.posture}, {report.protocol}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out)
    plt.close(fig)
    return out
