"""The paper-style figure of one simulated encounter (its Figures 12-14).

Four panels: both tracks with the domains drawn at intervals; separation over time; the
relative cone's apex angle over time; A's and B's headings over time.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # files only; never needs a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse as EllipsePatch  # noqa: E402

from evoguard.sim import SimResult  # noqa: E402


def _draw_domain(ax, xy, heading_rad, a_m, b_m, color) -> None:
    ax.add_patch(EllipsePatch(xy, 2 * a_m, 2 * b_m, angle=math.degrees(heading_rad),
                              fill=False, lw=0.8, color=color, alpha=0.7))


def plot_run(res: SimResult, path: str, every_s: float | None = None) -> None:
    """Write the four-panel figure of ``res`` to ``path`` (PNG); domains every ``every_s``
    (default: about a dozen along the run)."""
    tr = res.trace
    t = np.array(tr.t_s)
    if every_s is None:
        every_s = max(res.tau_s, round(t[-1] / 12 / res.tau_s) * res.tau_s)
    a_xy, b_xy = np.array(tr.a_xy), np.array(tr.b_xy)
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(a_xy[:, 0], a_xy[:, 1], color="tab:purple", label="A (yields)")
    ax.plot(b_xy[:, 0], b_xy[:, 1], color="tab:green", label="B (holds course)")
    stride = max(1, round(every_s / res.tau_s))
    for i in range(0, len(t), stride):
        _draw_domain(ax, a_xy[i], tr.a_heading_rad[i], res.a_m, res.b_m, "tab:purple")
        _draw_domain(ax, b_xy[i], tr.b_heading_rad[i], res.a_m, res.b_m, "tab:green")
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(f"{res.scenario}: {res.domain} domain a={res.a_m:.1f} m, b={res.b_m:.1f} m "
                 f"(every {every_s:g} s)")
    ax.legend(loc="best")
    ax = axes[0, 1]
    ax.plot(t, tr.separation_m, label="centre distance")
    ax.plot(t, tr.domain_gap_m, label="gap between domains")
    ax.axhline(0.0, color="red", lw=0.8, ls="--")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.set_title(f"separation (min gap {res.min_domain_gap_m:.1f} m, "
                 f"intrusion: {'YES' if res.intrusion else 'no'})")
    ax.legend(loc="best")
    ax = axes[1, 0]
    ax.plot(t, tr.apex_angle_rad)
    ax.axvline(10.0, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("rad")
    ax.set_title(f"relative cone apex angle (mean 0-10 s: {res.mean_apex_angle_10s_rad:.4f})")
    ax = axes[1, 1]
    ax.plot(t, tr.a_heading_rad, label="A heading")
    ax.plot(t, np.unwrap(tr.b_heading_rad), label="B heading")
    if res.reback_step is not None:
        ax.axvline(res.reback_step * res.tau_s, color="grey", lw=0.8, ls=":", label="reback")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("rad (CCW from east)")
    ax.set_title("headings")
    ax.legend(loc="best")
    fig.savefig(path, dpi=110)
    plt.close(fig)
