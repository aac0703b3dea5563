"""Config: defaults, the shipped file, and a table of invalid cases naming the key."""

from pathlib import Path

import pytest

from companion import config
from companion.errors import ConfigError, ConfigErrors

DEPLOY = Path(__file__).parents[2] / "deploy" / "evoguard.toml"


def test_defaults():
    """No file: every key has its documented default."""
    cfg = config.load(None)
    assert cfg.avoid["mode"] == "active" and cfg.tau_s == 0.2
    assert cfg.link["connect"].startswith("udpin:")


def test_deploy_file_is_the_defaults():
    """deploy/evoguard.toml lists every key with its default (generated, kept in sync)."""
    assert DEPLOY.read_text() == config.defaults_toml()
    shipped, defaults = config.load(DEPLOY), config.load(None)
    for section in config.SPEC:
        assert getattr(shipped, section) == getattr(defaults, section)


CASES = [
    ({"avoid": {"tau_s": 0}}, "avoid.tau_s"),
    ({"avoid": {"tau_s": "fast"}}, "avoid.tau_s"),
    ({"avoid": {"mode": "aggressive"}}, "avoid.mode"),
    ({"avoid": {"turn_rate_deg_s": -3}}, "avoid.turn_rate_deg_s"),
    ({"avoid": {"bogus": 1}}, "avoid.bogus"),
    ({"link": {"connect": "udp:nowhere"}}, "link.connect"),
    ({"link": {"sysid": 300}}, "link.sysid"),
    ({"traffic": {"own_icao": 0x1000000}}, "traffic.own_icao"),
    ({"traffic": {"max_tracks": 0}}, "traffic.max_tracks"),
    ({"traffic": {"trusted_sysids": [1, 999]}}, "traffic.trusted_sysids[1]"),
    ({"command": {"setpoint_rate_hz": 2}}, "command.setpoint_rate_hz"),
    ({"log": {"level": "loud"}}, "log.level"),
    ({"extra": {}}, "extra"),
    ({"right_of_way": {"head_on_deg": 120.0}}, "right_of_way.head_on_deg"),
    ({"right_of_way": {"priorities": {"tailnum:N1": 2}}}, "right_of_way.priority.tailnum:N1"),
    ({"right_of_way": {"hard_floor_time_s": 9.0}}, "right_of_way.hard_floor_time_s"),
]


@pytest.mark.parametrize(("raw", "key"), CASES, ids=[k for _, k in CASES])
def test_invalid_values_name_the_key(raw, key):
    """Each invalid value is refused with a ConfigError whose key is the offending one."""
    with pytest.raises(ConfigError) as err:
        config.from_mapping(raw)
    assert err.value.key.endswith(key) or key in str(err.value)


def test_every_bad_key_is_reported_at_once_with_the_file(tmp_path):
    """Issue 14: only the first bad key was reported, without the file name."""
    import subprocess
    import sys
    from pathlib import Path

    f = tmp_path / "evoguard.toml"
    f.write_text('[link]\nconnect = "http://x:1"\nbogus = 1\n[avoid]\ntau_s = -1\n'
                 'turn_rate_deg_s = "fast"\n[nosuch]\n')
    with pytest.raises(ConfigErrors) as err:
        config.load(f)
    keys = [e.key for e in err.value.errors]
    assert keys == ["nosuch", "link.bogus", "link.connect", "avoid.tau_s",
                    "avoid.turn_rate_deg_s"]
    assert str(err.value).startswith(f"{f}: 5 problems:")
    exe = Path(sys.executable).with_name("evoguard")
    out = subprocess.run([str(exe), "run", "--config", str(f)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert str(f) in out.stderr and all(k in out.stderr for k in keys)
