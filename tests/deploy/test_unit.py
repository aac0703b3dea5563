"""deploy/evoguard.service read as data: the settings issue 7 asks for are there (runs where
systemd is not installed; test_install.py has systemd's own verdict)."""

import configparser
from pathlib import Path

UNIT = Path(__file__).parents[2] / "deploy" / "evoguard.service"


def unit() -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> every value (systemd keys repeat; configparser would keep one)."""
    out: dict[str, dict[str, list[str]]] = {}
    sec = None
    for raw in UNIT.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            sec = out.setdefault(line.strip("[]"), {})
            continue
        key, _, val = line.partition("=")
        assert sec is not None and key, raw
        sec.setdefault(key, []).append(val)
    return out


def test_notify_watchdog_restart_and_user():
    s = unit()["Service"]
    assert s["Type"] == ["notify"] and s["Restart"] == ["on-failure"]
    assert s["WatchdogSec"] == ["5s"] and s["NotifyAccess"] == ["main"]
    assert s["User"] == ["evoguard"] and s["Group"] == ["evoguard"]
    assert s["ExecStart"][0].startswith("/opt/evoguard/venv/bin/evoguard run --config ")


def test_hardening():
    s = unit()["Service"]
    assert s["CapabilityBoundingSet"] == [""] and s["AmbientCapabilities"] == [""]
    for key in ("NoNewPrivileges", "ProtectHome", "PrivateTmp", "ProtectKernelTunables",
                "RestrictSUIDSGID", "LockPersonality", "RestrictNamespaces"):
        assert s[key] == ["yes"], key
    assert s["ProtectSystem"] == ["strict"] and s["StateDirectory"] == ["evoguard"]
    assert s["RestrictAddressFamilies"] == ["AF_INET AF_INET6 AF_UNIX"]
    assert s["DevicePolicy"] == ["closed"] and s["DeviceAllow"] == ["/dev/ttyACM0 rw"]
    assert "PrivateDevices" not in s  # it would hide the serial port


def test_parses_as_ini():
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.read_string(UNIT.read_text())
    assert set(cp.sections()) == {"Unit", "Service", "Install"}
