"""Issue 14: the first `evoguard demo` a new user runs is the one that counts.

- cold: a fresh copy of the sources with an empty numba cache (the kernels compile, ~15 s on a
  PC) still resolves: the vehicle starts flying only once the daemon is ready;
- a working directory holding a folder named ``evoguard`` (the parent of a default clone) cannot
  shadow the packages of the mock's subprocess;
- a mock that dies ends the demo at once, with one line that says what it said.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from evoguard.demo import DemoError, run_demo

pytestmark = [pytest.mark.realtime, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
EVOGUARD = Path(sys.executable).with_name("evoguard")


def _fresh_copy(dst: Path) -> Path:
    """The files a fresh clone has (git's tracked files, as they are in the work tree):
    no ``__pycache__``, so no compiled kernels either."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                            timeout=60)
    if listed.returncode != 0:
        pytest.skip("not a git checkout: cannot tell which files a fresh clone has")
    for rel in filter(None, listed.stdout.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    return dst


def test_cold_first_demo_on_a_fresh_copy_resolves(tmp_path: Path) -> None:
    """Empty kernel cache + fresh sources: the demo resolves, and the kernels were really
    compiled in that run (the empty cache is filled by it)."""
    clone = _fresh_copy(tmp_path / "clone")
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(clone))
    env.pop("NUMBA_DISABLE_JIT", None)
    where = subprocess.run([sys.executable, "-P", "-c", "import evo, sitl_mock; "
                            "print(evo.__file__, sitl_mock.__file__)"],
                           env=env, capture_output=True, text=True, timeout=60)
    assert where.stdout.count(str(clone)) == 2, where.stdout  # the copy's code runs, not ours
    out = subprocess.run([sys.executable, "-P", "-m", "evoguard", "demo", "--json"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout + out.stderr
    assert '"resolved": true' in out.stdout
    assert '"intrusion": false' in out.stdout
    compiled = [p for p in cache.rglob("*") if p.suffix in (".nbi", ".nbc")]
    assert compiled, "the kernel cache stayed empty: this run did not compile cold"



def test_demo_from_a_folder_holding_an_evoguard_directory(tmp_path: Path) -> None:
    """The parent of a clone named ``evoguard``: `python -m sitl_mock` would put it on sys.path
    and the empty folder would shadow the package (the mock died at t = 0)."""
    (tmp_path / "evoguard" / "evoguard").mkdir(parents=True)
    (tmp_path / "evoguard" / "sitl_mock").mkdir()
    out = subprocess.run([str(EVOGUARD), "demo", "--speedup", "10"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    assert "resolved             yes" in out.stdout


def test_a_dead_mock_ends_the_demo_at_once_with_its_words(tmp_path: Path) -> None:
    """The mock refuses a bad fault at start-up: the demo stops within seconds (not after the
    scenario's full 17 s of wall time at 5x) and says what the mock said."""
    t0 = time.monotonic()
    with pytest.raises(DemoError) as err:
        run_demo("paper-s1", 5.0, workdir=str(tmp_path), mock_args=["--fault", "nonsense=1"])
    took = time.monotonic() - t0
    assert "mock vehicle exited" in str(err.value)
    assert "nonsense" in str(err.value)
    assert "\n" not in str(err.value)
    assert took < 12.0, f"the demo went on for {took:.1f} s after the mock died"
