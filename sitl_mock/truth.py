"""Ground truth of every vehicle, one row per vehicle per step, as JSONL or CSV (by suffix).

Columns: t_s, id, role, x_east_m, y_north_m, alt_m (above the origin plane), vn_m_s, ve_m_s,
vd_m_s, course_deg (ground track, clockwise from north), speed_m_s (ground), mode, armed.
Tests score separation from this file, independently of what any client believes.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import IO, Any

COLUMNS = ("t_s", "id", "role", "x_east_m", "y_north_m", "alt_m", "vn_m_s", "ve_m_s", "vd_m_s",
           "course_deg", "speed_m_s", "mode", "armed")


def row(t_s: float, vid: str, role: str, x: float, y: float, z: float,
        vel_ned: tuple[float, float, float], mode: str, armed: bool) -> dict[str, Any]:
    vn, ve, vd = vel_ned
    return {"t_s": round(t_s, 6), "id": vid, "role": role, "x_east_m": round(x, 4),
            "y_north_m": round(y, 4), "alt_m": round(z, 4), "vn_m_s": round(vn, 4),
            "ve_m_s": round(ve, 4), "vd_m_s": round(vd, 4),
            "course_deg": round(math.degrees(math.atan2(ve, vn)) % 360.0, 3),
            "speed_m_s": round(math.hypot(vn, ve), 4), "mode": mode, "armed": armed}


class TruthWriter:
    """Writes rows to ``path`` (``.csv``: CSV with a header; anything else: JSON lines)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh: IO[str] = self.path.open("w", newline="")
        self._csv = csv.DictWriter(self._fh, COLUMNS) if self.path.suffix == ".csv" else None
        if self._csv:
            self._csv.writeheader()

    def write(self, rows: list[dict[str, Any]]) -> None:
        if self._csv:
            self._csv.writerows(rows)
        else:
            self._fh.write("".join(json.dumps(r) + "\n" for r in rows))

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def read(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a truth file (numbers as floats, armed as bool) — for tests and tools."""
    p = Path(path)
    if p.suffix != ".csv":
        return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]
    out = []
    with p.open(newline="") as fh:
        for r in csv.DictReader(fh):
            d: dict[str, Any] = {k: (r[k] if k in ("id", "role", "mode") else float(r[k]))
                                 for k in COLUMNS if k != "armed"}
            d["armed"] = r["armed"] == "True"
            out.append(d)
    return out
