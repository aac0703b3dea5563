"""The compiled kernels (evo.kernels) give what the readable Python/numpy paths give.

Each compiled function is compared with the reference it replaces, on random geometry that
includes near-field and overlapping domains, inflation discs and finite horizons; and whole
decisions are compared with the kernels switched off (``kernels.AVAILABLE = False``).
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from evo import cones_batch as cb
from evo import kernels
from evo.choose import _arcs_py, _union_py, blocked_compiled
from evo.cones_scalar import edges_scalar, entry_time_scalar
from evo.decide import Phase
from evo.decision import Aircraft, Config, Memory, Snapshot, decide
from evo.detect import detect, detect_np
from evo.domain import Ellipse

needs_jit = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not available")


def _snapshot(seed: int, n: int, inflate: bool = False, near: bool = False) -> Snapshot:
    rng = np.random.default_rng(seed)
    own = Aircraft(rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-math.pi, math.pi),
                   rng.uniform(5, 30), Ellipse(rng.uniform(10, 40), rng.uniform(5, 10)), id="A")
    lo, hi = (5.0, 120.0) if near else (60.0, 900.0)
    intr = []
    for k in range(n):
        d, b = rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)
        intr.append(Aircraft(own.x_m + d * math.cos(b), own.y_m + d * math.sin(b),
                             rng.uniform(-math.pi, math.pi), rng.uniform(0, 35),
                             Ellipse(rng.uniform(10, 40), rng.uniform(5, 10)), id=f"I{k}",
                             inflation_m=float(rng.uniform(0, 20)) if inflate and k % 2 else 0.0))
    return Snapshot(own, tuple(intr), own.x_m + 600.0, own.y_m)


CASES = [(seed, n, inflate, near) for seed in range(12) for n in (1, 3, 20)
         for inflate in (False, True) for near in (False, True)]


@needs_jit
@pytest.mark.parametrize(("seed", "n", "inflate", "near"), CASES)
def test_compiled_detection_equals_the_numpy_detection(seed, n, inflate, near):
    snap = _snapshot(seed, n, inflate, near)
    for cfg in (Config(turn_rate_rad_s=0.5), Config(turn_rate_rad_s=0.5, horizon_s=20.0)):
        got = detect(snap, cfg)
        ref = detect_np(snap, cfg, np.arange(n))
        for name in ("center", "apex", "forms", "right", "left", "entry_s", "reach_s",
                     "range_m", "own_velocity"):
            np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-9,
                                       atol=1e-9, err_msg=name)
        for name in ("inside", "conflict", "closing", "active"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
        assert got.gated_out == ref.gated_out


@needs_jit
@pytest.mark.parametrize("seed", range(30))
def test_compiled_edges_and_entry_times_equal_the_scalar_reference(seed):
    rng = np.random.default_rng(seed)
    n = 25
    c = rng.uniform(-200, 200, (n, 2))
    forms = cb.sum_forms(cb.ellipse_form(30.0, 12.0, rng.uniform(-3, 3)),
                         cb.ellipse_forms(rng.uniform(5, 40, n), rng.uniform(3, 20, n),
                                          rng.uniform(-3, 3, n)),
                         rng.uniform(0, 10, n))
    # the per-row compiled functions every kernel is built from, called one row at a time
    edges = [kernels._edges(c[j, 0], c[j, 1], forms[j]) for j in range(n)]
    right, left = np.array(edges).T
    w = rng.uniform(-40, 40, (n, 2))
    t = [kernels._entry_if_hit(c[j, 0], c[j, 1], w[j, 0], w[j, 1], right[j], left[j], forms[j])
         for j in range(n)]
    for j in range(n):
        r, lf = edges_scalar(c[j, 0], c[j, 1], forms[j].tolist())
        if r is None:
            assert math.isnan(right[j]) and t[j] == 0.0
            continue
        assert right[j] == pytest.approx(r, abs=1e-12) and left[j] == pytest.approx(lf, abs=1e-12)
        off = (math.atan2(w[j, 1], w[j, 0]) - r) % (2 * math.pi)
        if 0.0 < off < lf - r:
            ref = entry_time_scalar(c[j, 0], c[j, 1], w[j, 0], w[j, 1], forms[j].tolist())
            assert t[j] == pytest.approx(ref, rel=1e-12, abs=1e-12)
        else:
            assert t[j] == math.inf


@needs_jit
@pytest.mark.parametrize("seed", range(40))
def test_compiled_blocked_union_equals_the_python_union(seed):
    snap = _snapshot(seed, 1 + seed % 15, near=seed % 3 == 0)
    det = detect_np(snap, Config(turn_rate_rad_s=0.5), np.arange(len(snap.intruders)))
    rng = np.random.default_rng(seed)
    for speed, heading, margin in ((snap.own.speed_m_s, snap.own.heading_rad, 0.01),
                                   (rng.uniform(2, 40), rng.uniform(-4, 4), rng.uniform(0, 0.2))):
        rows = np.flatnonzero(det.active)
        arcs = _arcs_py(det.apex[rows].tolist(), det.right[rows].tolist(),
                        det.left[rows].tolist(), det.inside[rows].tolist(), speed)
        ref = _union_py(arcs[0], arcs[1], heading, margin)
        # _union_py stops at a full-circle arc before _closed; compare what both say
        got = blocked_compiled(det.apex, det.right, det.left, det.active, speed, heading, margin)
        assert got.full == ref.full
        assert len(got.intervals) == len(ref.intervals)
        for (a, b), (c, d) in zip(got.intervals, ref.intervals, strict=True):
            assert a == pytest.approx(c, abs=1e-12) and b == pytest.approx(d, abs=1e-12)


@needs_jit
@pytest.mark.parametrize("seed", range(20))
def test_turned_clear_equals_a_fresh_detection_at_the_turned_heading(seed):
    snap = _snapshot(seed, 1 + seed % 6, inflate=seed % 2 == 1, near=seed % 3 == 0)
    cfg = Config(turn_rate_rad_s=0.5, horizon_s=30.0 if seed % 2 else math.inf)
    det = detect(snap, cfg)
    own = snap.own
    for offset in np.linspace(-1.0, 1.0, 9):
        turned = replace(own, heading_rad=own.heading_rad + offset)
        ref = detect_np(Snapshot(turned, snap.intruders, snap.goal_x_m, snap.goal_y_m), cfg,
                        np.arange(len(snap.intruders)))
        want = not (ref.inside.any() or ref.conflict.any())
        got = kernels.turned_clear(det.center, det.apex, det.forms, own.heading_rad + offset,
                                   own.speed_m_s, own.domain.a_m, own.domain.b_m,
                                   float(cfg.horizon_s))
        assert got == want


def _decisions(snaps, memory, cfg):
    return [decide(s, memory, cfg) for s in snaps]


@needs_jit
@pytest.mark.parametrize("committed", [False, True])
@pytest.mark.parametrize("n", [1, 4, 30])
def test_whole_decisions_are_the_same_with_the_kernels_off(monkeypatch, n, committed):
    snaps = [_snapshot(s, n, inflate=s % 2 == 1, near=s % 3 == 0) for s in range(25)]
    memory = Memory(Phase.AVOIDING, -1, frozenset({"I0"})) if committed else Memory()
    cfg = Config(turn_rate_rad_s=math.pi / 3, paper_head_on=False, horizon_s=60.0,
                 speed_options_m_s=(10.0,))
    fast = _decisions(snaps, memory, cfg)
    monkeypatch.setattr(kernels, "AVAILABLE", False)
    slow = _decisions(snaps, memory, cfg)
    for a, b in zip(fast, slow, strict=True):
        assert a.rule == b.rule
        assert a.heading_rad == pytest.approx(b.heading_rad, abs=1e-9)
        assert a.speed_m_s == b.speed_m_s and a.side == b.side and a.feasible == b.feasible
        assert a.time_to_intrusion_s == pytest.approx(b.time_to_intrusion_s, rel=1e-9)
        assert a.memory == b.memory
        assert a.to_dict().keys() == b.to_dict().keys()
        assert len(a.conflicts) == len(b.conflicts)


_MDWE_PROBE = r"""
import ctypes, json, math, sys
libc = ctypes.CDLL(None, use_errno=True)
if libc.prctl(65, 1, 0, 0, 0) != 0:  # PR_SET_MDWE, PR_MDWE_REFUSE_EXEC_GAIN (Linux >= 6.3)
    print(json.dumps({"skip": "prctl(PR_SET_MDWE) not supported"})); sys.exit(0)
from evo import kernels
from evo.decision import Aircraft, Config, Memory, Snapshot, decide
from evo.domain import Ellipse
dom = Ellipse(20.0, 10.0)
snap = Snapshot(Aircraft(0, 0, 0, 20, dom, id="A"), (Aircraft(400, 10, math.pi, 20, dom, id="B"),),
                1000, 0)
d = decide(snap, Memory(), Config(turn_rate_rad_s=0.5, paper_head_on=False))
print(json.dumps({"available": kernels.AVAILABLE, "why": kernels.WHY_NOT, "rule": d.rule}))
"""


def test_a_process_that_may_not_map_executable_memory_falls_back_to_python():
    """Under a W^X policy (systemd's MemoryDenyWriteExecute=yes, here the kernel's own
    PR_SET_MDWE) numba cannot JIT: evo must still import and decide, on the Python path."""
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _MDWE_PROBE], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    if "skip" in out:
        pytest.skip(out["skip"])
    assert out["available"] is False and "executable memory" in out["why"]
    assert out["rule"] == "avoid"
