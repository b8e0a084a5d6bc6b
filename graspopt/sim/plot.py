"""The object's displacement over time in a simulation (matplotlib, the ``viz`` extra)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .protocols import HOLD_DISPLACEMENT_M
from .simulate import SimReport

__all__ = ["plot_displacement"]


def plot_displacement(report: SimReport, path: str | Path, title: str = "") -> Path:
    """One line per trial: the centre of mass's displacement [mm] against time [s], its bound dashed.

    The bound is 5 mm, or 5 cm under the ``benchmark`` protocol.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig: Any = plt.figure(figsize=(6.0, 3.6), dpi=110)
    ax = fig.add_subplot()
    for t in report.trials:
        ax.plot(t.times_s, 1e3 * t.displacement_m, label=f"{t.name} ({'holds' if t.held else 'falls'})")
    bound = max((t.bound_displacement_m for t in report.trials), default=HOLD_DISPLACEMENT_M)
    ax.axhline(1e3 * bound, color="k", linestyle="--", linewidth=0.8, label=f"{1e3 * bound:g} mm")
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
