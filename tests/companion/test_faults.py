"""Faults (issue 7) with the mock's fault injection: the daemon in-process, the mock a
subprocess, real UDP, scored on the mock's ground truth. Behaviour per fault:
docs/operations.md, "Faults". (Done so far: loss and latency; the rest is listed there.)"""

import json

import pytest

from evoguard.demo import run_demo

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]
SPEEDUP = 5.0


def decision_lines(path):
    return [json.loads(x) for x in path.read_text().splitlines()]


@pytest.mark.parametrize("name", ["paper-s1", "crossing-90"])
@pytest.mark.parametrize("fault", [["--fault", "loss_pct=30"],
                                   ["--fault", "latency_s=0.3", "--fault", "jitter_s=0.1"]],
                         ids=["loss30", "latency300-jitter100"])
def test_loss_and_latency_still_no_intrusion(tmp_path, name, fault, request):
    """30 % loss, or 300 ms latency with 100 ms jitter, both directions: still resolved with no
    domain intrusion on ground truth; every decision-log line is whole JSON."""
    if request.node.callspec.id == "loss30-crossing-90":
        request.applymarker(pytest.mark.xfail(strict=True, reason=(
            "daemon finding (issue 7): with 30 % loss the crossing-90 encounter ends in a domain "
            "intrusion on ground truth (min separation 49.6 m, control taken and handed back); "
            "reproduced twice, not yet diagnosed")))
    keep: dict = {}
    res = run_demo(name, SPEEDUP, workdir=str(tmp_path), mock_args=fault, keep=keep)
    assert not res.intrusion, res
    assert res.took_control and res.handed_back, res
    assert len(decision_lines(keep["decisions"])) == res.decisions_logged > 0
