"""``--plot``: own-ship track, traffic tracks and decisions on a map-like plane (x east, y north,
metres, in the track table's local frame: origin at the own-ship's first fix)."""

from __future__ import annotations

from pathlib import Path

from companion.replay import ReplayResult

_STATUS_COLOUR = {"watching": "tab:orange", "avoiding": "tab:red"}


def plot_replay(res: ReplayResult, path: str | Path) -> None:
    """Write a PNG; OSError if ``path`` cannot be written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8))
    try:
        if res.own_track:
            xs, ys = [p[1] for p in res.own_track], [p[2] for p in res.own_track]
            ax.plot(xs, ys, "-", color="tab:blue", lw=1.2, label="own-ship")
            ax.plot(xs[0], ys[0], "o", color="tab:blue")
        for tid, pts in sorted(res.traffic.items()):
            ax.plot([p[1] for p in pts], [p[2] for p in pts], "--", lw=1, label=f"traffic {tid}")
        for status, colour in _STATUS_COLOUR.items():
            pts = [(r["own"]["x_m"], r["own"]["y_m"]) for r in res.records
                   if r["status"] == status and r["own"] is not None]
            if pts:
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=8, color=colour,
                           label=f"{status} ({len(pts)} ticks)", zorder=3)
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.3)
        ax.set_title(f"{Path(res.path).name}: {res.duration_s:.0f} s, "
                     f"{len(res.conflicts())} conflict track(s)", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
