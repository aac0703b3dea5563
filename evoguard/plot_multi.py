"""Figure of one general (multi-intruder) run: tracks with domains, domain gap, A's heading."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # files only; never needs a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse as EllipsePatch  # noqa: E402

from evoguard.sim_multi import MultiResult  # noqa: E402

COLORS = ("tab:green", "tab:orange", "tab:red", "tab:brown", "tab:pink", "tab:olive")


def _domain(ax, xy, heading_rad: float, a_m: float, b_m: float, color: str) -> None:
    ax.add_patch(EllipsePatch(xy, 2 * a_m, 2 * b_m, angle=math.degrees(heading_rad),
                              fill=False, lw=0.7, color=color, alpha=0.6))


def plot_multi(res: MultiResult, path: str) -> None:
    """Write a three-panel PNG of ``res``: tracks (domains at ~12 instants), gap, heading."""
    tr = res.trace
    t = np.array(tr.t_s)
    own = np.array(tr.own_xy)
    intr = np.array(tr.intruders_xy)  # (steps, n, 2)
    fig, axes = plt.subplots(1, 3, figsize=(16, 5), constrained_layout=True)
    ax = axes[0]
    ax.plot(own[:, 0], own[:, 1], color="tab:purple", label="A (yields)")
    stride = max(1, len(t) // 12)
    for i in range(0, len(t), stride):
        _domain(ax, own[i], tr.own_heading_rad[i], res.own_a_m, res.own_b_m, "tab:purple")
        for k, (a, b) in enumerate(res.intruder_domains):
            _domain(ax, intr[i, k], tr.intruders_heading_rad[i][k], a, b, COLORS[k % 6])
    for k in range(intr.shape[1]):
        ax.plot(intr[:, k, 0], intr[:, k, 1], color=COLORS[k % 6], label=f"intruder {k + 1}")
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.legend(fontsize=7)
    ax.set_title(f"{res.scenario} ({res.domain}, {res.orientation})")
    gap = np.clip(np.array(tr.gap_m, float), None, 200.0)
    axes[1].plot(t, gap)
    axes[1].axhline(0.0, color="k", lw=0.8)
    axes[1].set_xlabel("t (s)")
    axes[1].set_ylabel("least domain gap (m, clipped at 200)")
    axes[2].plot(t, np.degrees(tr.own_heading_rad))
    axes[2].set_xlabel("t (s)")
    axes[2].set_ylabel("A heading (deg, CCW from east)")
    fig.savefig(path, dpi=90)
    plt.close(fig)
