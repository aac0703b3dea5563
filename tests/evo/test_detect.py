"""Detection: the plain-Python path for few intruders equals the numpy pass."""

import math

import numpy as np
import pytest

from evo.decision import Aircraft, Config, Snapshot
from evo.detect import _gate, detect, detect_np
from evo.domain import Ellipse


@pytest.mark.parametrize("seed", range(5))
def test_small_and_numpy_paths_agree(seed):
    """Same cones, entry times and flags (mixed inflation included) from both paths."""
    rng = np.random.default_rng(seed)
    own = Aircraft(0, 0, 0.3, 20, Ellipse(20, 10), id="A")
    intr = tuple(Aircraft(*rng.uniform(-400, 400, 2), rng.uniform(-3, 3), rng.uniform(0, 30),
                          Ellipse(*sorted(rng.uniform(5, 40, 2), reverse=True)), id=f"I{k}",
                          inflation_m=float(rng.choice([0.0, 7.5])))
                 for k in range(8))
    snap = Snapshot(own, intr, 600, 0)
    cfg = Config(turn_rate_rad_s=math.pi / 3, horizon_s=30.0)
    a, b = detect(snap, cfg), detect_np(snap, cfg, _gate(snap, cfg))
    for name in ("center", "apex", "right", "left", "entry_s", "range_m"):
        # atol: the numpy pass gives uninflated rows a 1-micrometre disc (cones_batch.TINY_DISC)
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-6, atol=1e-6)
    for name in ("inside", "conflict", "closing", "active"):
        assert (getattr(a, name) == getattr(b, name)).all(), name


def test_rows_replaced_away_fall_back_to_the_arrays():
    """A caller that drops rows with dataclasses.replace (as the daemon's planner does) gets
    answers from the arrays, not from the stale plain lists of the full detection."""
    import dataclasses

    own = Aircraft(0, 0, 0.0, 20, Ellipse(20, 10), id="A")
    intr = (Aircraft(300, 0, math.pi, 20, Ellipse(20, 10), id="B"),
            Aircraft(0, 900, 0.0, 20, Ellipse(20, 10), id="C"))
    det = detect(Snapshot(own, intr, 600, 0), Config(turn_rate_rad_s=1.0))
    assert det.any("conflict")
    keep = np.array([False, True])
    sub = dataclasses.replace(det, index=np.array([0]), conflict=det.conflict[keep],
                              inside=det.inside[keep], active=det.active[keep])
    assert sub.lists is None and not sub.any("conflict")
