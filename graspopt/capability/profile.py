"""A polar plot of capability profiles (matplotlib, the ``viz`` extra)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["plot_profile"]


def plot_profile(
    angles: FloatArray,
    curves: dict[str, FloatArray],
    path: Any,
    title: str = "",
    axes: tuple[str, str] = ("Y", "Z"),
) -> Any:
    """A polar plot of capability profiles (alpha against direction), saved as PNG.

    Args:
        angles: directions [rad], measured from the first axis towards the second.
        curves: label -> alpha [N] at each angle.
        path: the PNG file.
        title: plot title.
        axes: names of the plane's two axes.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5.4, 5.4), dpi=110)
    ax = fig.add_subplot(projection="polar")
    colors = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd"]
    for k, (label, alphas) in enumerate(curves.items()):
        a = np.append(angles, angles[0])
        r = np.maximum(np.nan_to_num(np.append(alphas, alphas[0])), 0.0)  # 0: not even w0 is held
        ax.plot(a, r, color=colors[k % 4], lw=2, label=label)
        ax.fill(a, r, color=colors[k % 4], alpha=0.12)
    ax.set_ylim(bottom=0.0)
    ax.set_xticks([0, math.pi / 2, math.pi, 3 * math.pi / 2])
    ax.set_xticklabels([f"+{axes[0]}", f"+{axes[1]}", f"-{axes[0]}", f"-{axes[1]}"])
    ax.set_title(title or "largest extra force held [N]", fontsize=10)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, -0.16), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
