"""Figure of one `evoguard demo` run: tracks with time marks, separation and domain gap over
time, and who was in control (issue 14: people would rather look than read)."""

from __future__ import annotations

import math
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; never needs a display
import matplotlib.pyplot as plt  # noqa: E402

COLORS = ("tab:orange", "tab:red", "tab:green", "tab:brown", "tab:pink", "tab:olive")
MARK_EVERY_S = 10.0


def _control_spans(timeline: list[tuple[float, str]], t_end: float) -> list[tuple[float, float]]:
    """Intervals (vehicle time) during which the daemon held control."""
    spans, start = [], None
    for t, state in timeline:
        if state == "active" and start is None:
            start = t
        elif state != "active" and start is not None:
            spans.append((start, t))
            start = None
    if start is not None:
        spans.append((start, t_end))
    return spans


def plot_demo(by_t: dict[float, dict[str, dict[str, Any]]], scn: Any,
              gaps: list[tuple[float, float, float]], timeline: list[tuple[float, str]],
              res: Any, path: str) -> None:
    """Write a two-panel PNG: the map (x east, y north) and separation / gap against time."""
    own_id = scn.ownship.id
    times = sorted(by_t)
    t_end = times[-1] if times else 0.0
    spans = _control_spans(timeline, t_end)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(14, 6), constrained_layout=True)
    ids = [own_id] + sorted({v for rows in by_t.values() for v in rows} - {own_id})
    for k, vid in enumerate(ids):
        pts = [(t, by_t[t][vid]) for t in times if vid in by_t[t]]
        if not pts:
            continue
        xs = [r["x_east_m"] for _, r in pts]
        ys = [r["y_north_m"] for _, r in pts]
        color = "tab:blue" if vid == own_id else COLORS[(k - 1) % len(COLORS)]
        ax.plot(xs, ys, color=color, lw=1.2, label=f"{vid} (own-ship)" if vid == own_id else vid)
        next_mark = 0.0
        for t, r in pts:
            if t >= next_mark:
                ax.plot(r["x_east_m"], r["y_north_m"], "o", ms=3, color=color)
                ax.annotate(f"{t:.0f}", (r["x_east_m"], r["y_north_m"]), fontsize=7,
                            color=color, xytext=(3, 3), textcoords="offset points")
                next_mark = t + MARK_EVERY_S
        if vid == own_id:
            for a, b in spans:
                seg = [(r["x_east_m"], r["y_north_m"]) for t, r in pts if a <= t <= b]
                if seg:
                    ax.plot(*zip(*seg, strict=True), color="tab:blue", lw=4, alpha=0.3)
    ax.plot([], [], color="tab:blue", lw=4, alpha=0.3, label="evoguard in control")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(f"{res.scenario}: tracks, marks every {MARK_EVERY_S:.0f} s")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    tg = [g[0] for g in gaps]
    bx.plot(tg, [g[1] for g in gaps], color="tab:gray", label="least separation (m)")
    bx.plot(tg, [g[2] if math.isfinite(g[2]) else float("nan") for g in gaps],
            color="tab:purple", label="least domain gap (m)")
    bx.axhline(0.0, color="tab:red", lw=0.8, ls="--")
    for a, b in spans:
        bx.axvspan(a, b, color="tab:blue", alpha=0.12)
    bx.axvspan(0, 0, color="tab:blue", alpha=0.12, label="evoguard in control")
    bx.set_xlabel("vehicle time (s)")
    bx.set_ylabel("m")
    verdict = "resolved" if res.resolved else "NOT resolved"
    bx.set_title(f"{verdict}; least gap {res.min_domain_gap_m:.1f} m "
                 f"(< 0: inside a domain the daemon protects)")
    bx.legend(loc="best", fontsize=8)
    bx.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
