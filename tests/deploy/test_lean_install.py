"""Issue 14: `pip install evoguard` on a companion computer pulls only what `evoguard run`
needs. scipy and matplotlib are extras (`evoguard[sim]`, `evoguard[plot]`): the daemon's code
must run without them, and what needs them says which extra to install, in one line.

The check runs a fresh interpreter in which importing scipy or matplotlib fails, as it would
in a lean install (the installed sizes, measured, are in docs/operations.md).
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

BLOCK = """
import sys
class _Lean:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('scipy', 'matplotlib'):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _Lean())
"""

DAEMON = BLOCK + """
import math
import companion.daemon, companion.cli, companion.replay, evoguard.cli
from evo import kernels
from evo.decision import Aircraft, Config, Memory, Snapshot, decide
from evo.domain import Ellipse
kernels.warm_up()
d = Ellipse(30.0, 15.0)
snap = Snapshot(Aircraft(0, 0, 0.0, 10.0, d, id='A'),
                (Aircraft(400, 0, math.pi, 10.0, d, id='B'),), 1000.0, 0.0)
dec = decide(snap, Memory(), Config(turn_rate_rad_s=math.radians(30), tau_s=0.2))
assert dec.phase.value != 'clear', dec
print('decided', dec.rule if hasattr(dec, 'rule') else dec.phase)
"""


def _run(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          timeout=240, cwd=ROOT)


def test_the_daemon_and_a_decision_run_without_the_extras() -> None:
    out = _run(DAEMON)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "decided" in out.stdout


def test_what_needs_an_extra_says_which_in_one_line() -> None:
    code = BLOCK + "import sys, evoguard.cli; sys.exit(evoguard.cli.main(sys.argv[1:]))"
    out = _run(code, "sim", "-s", "paper-s1")
    assert out.returncode == 2
    assert "pip install 'evoguard[sim]'" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_the_lean_dependencies_leave_the_heavy_libraries_to_extras() -> None:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = {d.split(">")[0].split("=")[0].split("[")[0].strip().lower()
             for d in meta["dependencies"]}
    assert not names & {"scipy", "matplotlib"}, names
    extras = meta["optional-dependencies"]
    assert any(d.startswith("scipy") for d in extras["sim"])
    assert any(d.startswith("matplotlib") for d in extras["plot"])
