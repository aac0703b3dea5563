"""The decision log: JSON lines, flushed per line, deterministic, rotated by size."""

import json
import math

from companion.decision_log import DecisionLog, dumps


def test_lines_are_flushed_and_parse(tmp_path):
    """Each record is one JSON line on disk as soon as it is written; inf becomes null."""
    log = DecisionLog(tmp_path / "d.jsonl", 1_000_000, 2)
    log.write({"t_s": 0.2, "ttc": math.inf, "b": 1})
    lines = (tmp_path / "d.jsonl").read_text().splitlines()  # before close: already flushed
    assert json.loads(lines[0]) == {"t_s": 0.2, "ttc": None, "b": 1}
    log.close()


def test_deterministic_output():
    """Same record, same bytes: sorted keys, no wall clock."""
    assert dumps({"b": 1.5, "a": [1, 2]}) == dumps({"a": [1, 2], "b": 1.5}) == \
        '{"a":[1,2],"b":1.5}'


def test_rotation_bounds_the_size(tmp_path):
    """Past max_bytes the file rotates; at most backups old files are kept; no line is split."""
    log = DecisionLog(tmp_path / "d.jsonl", 10_000, 2)
    for i in range(2000):
        log.write({"i": i, "pad": "x" * 40})
    log.close()
    files = sorted(tmp_path.iterdir())
    assert [f.name for f in files] == ["d.jsonl", "d.jsonl.1", "d.jsonl.2"]
    for f in files:
        assert f.stat().st_size <= 10_000
        for line in f.read_text().splitlines():
            json.loads(line)
    last = json.loads((tmp_path / "d.jsonl").read_text().splitlines()[-1])
    assert last["i"] == 1999


def test_a_missing_folder_is_refused_not_created(tmp_path):
    """Issue 14: the log's folder is not made silently (a typo made a tree at the root)."""
    import pytest

    from companion.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        DecisionLog(tmp_path / "no" / "such" / "d.jsonl", 1_000_000, 2)
    assert err.value.key == "log.decisions" and "does not exist" in str(err.value)
    assert not (tmp_path / "no").exists()


def test_run_with_a_log_in_a_missing_folder_is_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("evoguard")
    out = subprocess.run([str(exe), "run", "--connect", "udpin:127.0.0.1:0", "--decisions",
                          str(tmp_path / "missing" / "d.jsonl")], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2, out.stderr
    assert "log.decisions" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "missing").exists()
