"""`evoguard run --config FILE` (a subprocess, as users run it): every invalid config in the
table exits 2 with one line on stderr naming the key, before any socket is opened."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(120)

CASES = [
    ('[avoid]\ntau_s = 0\n', "avoid.tau_s"),
    ('[avoid]\ntau_s = "fast"\n', "avoid.tau_s"),
    ('[avoid]\nmode = "aggressive"\n', "avoid.mode"),
    ('[avoid]\nbogus_key = 1\n', "bogus_key"),
    ('[nonsense]\nx = 1\n', "nonsense"),
    ('[link]\nconnect = "carrier-pigeon"\n', "link.connect"),
    ('[link]\nconnect = "udpin:127.0.0.1:99999"\n', "link.connect"),
    ('[link]\nsysid = 300\n', "link.sysid"),
    ('[link]\ncompid = 0\n', "link.compid"),
    ('[traffic]\nmax_tracks = 0\n', "traffic.max_tracks"),
    ('[traffic]\ntrusted_sysids = [1, 999]\n', "traffic.trusted_sysids[1]"),
    ('[traffic]\nown_icao = 16777216\n', "traffic.own_icao"),
    ('[command]\nsetpoint_rate_hz = 1.0\n', "command.setpoint_rate_hz"),
    ('[log]\nmax_bytes = 10\n', "log.max_bytes"),
    ('[log]\nlevel = "loud"\n', "log.level"),
    ('[security]\nrequire_signing = true\n', "security.require_signing"),
    ('[security]\nrequire_signing = "yes"\n', "security.require_signing"),
    ('[security]\nsigning_key_file = "/nonexistent/key"\n', "security.signing_key_file"),
    ('[security]\nadsb_sysids = [0]\n', "security.adsb_sysids[0]"),
    ('[security]\nallowed_peers = ["127.0.0.1:port"]\n', "security.allowed_peers[0]"),
    ('[security]\nlink_id = 256\n', "security.link_id"),
    ('this is = = not toml\n', "evoguard.toml"),
]


@pytest.mark.parametrize(("text", "key"), CASES, ids=[k for _, k in CASES])
def test_invalid_config_exits_2_naming_the_key(tmp_path, text, key):
    cfg = tmp_path / "evoguard.toml"
    cfg.write_text(text)
    r = subprocess.run([sys.executable, "-m", "evoguard", "run", "--config", str(cfg)],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], r.stderr
    assert r.stdout == ""


def test_world_readable_key_file_exits_2_naming_the_key(tmp_path):
    key = tmp_path / "signing.key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o644)
    cfg = tmp_path / "evoguard.toml"
    cfg.write_text(f'[security]\nsigning_key_file = "{key}"\nrequire_signing = true\n')
    r = subprocess.run([sys.executable, "-m", "evoguard", "run", "--config", str(cfg)],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "security.signing_key_file" in r.stderr and "0644" in r.stderr
    assert bytes(range(32)).hex() not in r.stderr and len(r.stderr.strip().splitlines()) == 1
