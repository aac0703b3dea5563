"""deploy/install.sh into a throwaway root, and the unit it installs checked by systemd's own
tools (systemd-analyze verify and security, offline, against that root)."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).parents[2]
INSTALL = REPO / "deploy" / "install.sh"
UNIT = REPO / "deploy" / "evoguard.service"
pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]


def install(root: Path, *extra: str) -> subprocess.CompletedProcess:
    # --no-deps: the test checks the installer, not numpy's wheels (the venv still builds
    # and installs evoguard itself with pip, as on a real machine).
    return subprocess.run(["sh", str(INSTALL), "--root", str(root), "--python", sys.executable,
                           "--pip-args", "--no-deps", *extra],
                          capture_output=True, text=True, timeout=200)


def test_install_is_idempotent_keeps_user_config_and_uninstalls(tmp_path):
    """First run installs venv, entry point, config and unit; a second run upgrades in place and
    keeps the edited config (new defaults beside it); --uninstall removes unit and venv only."""
    root = tmp_path / "root"
    r = install(root)
    assert r.returncode == 0, r.stderr
    exe = root / "opt/evoguard/venv/bin/evoguard"
    assert exe.exists() and (root / "etc/systemd/system/evoguard.service").read_text() == \
        UNIT.read_text()
    cfg = root / "etc/evoguard/evoguard.toml"
    assert cfg.read_text() == (REPO / "deploy/evoguard.toml").read_text()
    assert "not creating user" in r.stdout
    assert (cfg.stat().st_mode & 0o777) == 0o640
    assert (root / "var/lib/evoguard").is_dir()
    # the installed code runs (stdlib-only module: deps were not installed)
    py = root / "opt/evoguard/venv/bin/python"
    out = subprocess.run([str(py), "-c", "import companion.sdnotify as s; print(s.__file__)"],
                         capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    assert str(root) in out

    cfg.write_text(cfg.read_text().replace('mode = "active"', 'mode = "advisory"'))
    r2 = install(root)
    assert r2.returncode == 0, r2.stderr
    assert 'mode = "advisory"' in cfg.read_text()
    assert (root / "etc/evoguard/evoguard.toml.dist").exists()
    assert "kept" in r2.stdout

    r3 = subprocess.run(["sh", str(INSTALL), "--root", str(root), "--uninstall"],
                        capture_output=True, text=True, timeout=60)
    assert r3.returncode == 0, r3.stderr
    assert not (root / "opt/evoguard").exists()
    assert not (root / "etc/systemd/system/evoguard.service").exists()
    assert cfg.exists() and (root / "var/lib/evoguard").is_dir()
    r4 = subprocess.run(["sh", str(INSTALL), "--root", str(root), "--uninstall"],
                        capture_output=True, text=True, timeout=60)
    assert r4.returncode == 0


def test_unknown_option_exits_2(tmp_path):
    r = subprocess.run(["sh", str(INSTALL), "--bogus"], capture_output=True, text=True)
    assert r.returncode == 2 and "--bogus" in r.stderr


def _fake_root(tmp_path: Path) -> Path:
    """The unit as installed, a stand-in ExecStart, and systemd's own units (sysinit.target...)
    so systemd-analyze can resolve the dependencies inside --root."""
    root = tmp_path / "sd"
    (root / "etc/systemd/system").mkdir(parents=True)
    shutil.copy(UNIT, root / "etc/systemd/system/evoguard.service")
    exe = root / "opt/evoguard/venv/bin/evoguard"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    shutil.copytree("/usr/lib/systemd/system", root / "usr/lib/systemd/system", symlinks=True)
    return root


needs_systemd = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None or not Path("/usr/lib/systemd/system").is_dir(),
    reason="systemd-analyze not installed")


@needs_systemd
def test_systemd_analyze_verify_passes(tmp_path):
    root = _fake_root(tmp_path)
    r = subprocess.run(["systemd-analyze", "verify", f"--root={root}",
                        str(root / "etc/systemd/system/evoguard.service")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr


@needs_systemd
def test_systemd_analyze_security_exposure_is_ok(tmp_path):
    """'OK' in systemd's scale is exposure < 2.0 (docs/operations.md quotes the figure)."""
    root = _fake_root(tmp_path)
    r = subprocess.run(["systemd-analyze", "security", "--offline=true", f"--root={root}",
                        "--no-pager", str(root / "etc/systemd/system/evoguard.service")],
                       capture_output=True, text=True, timeout=60)
    m = re.search(r"Overall exposure level for evoguard.service: ([\d.]+) (\w+)", r.stdout)
    assert m, r.stdout[-500:] + r.stderr
    assert float(m.group(1)) < 2.0 and m.group(2) == "OK", m.group(0)
