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
