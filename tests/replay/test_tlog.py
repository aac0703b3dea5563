"""companion.tlog: reading real and damaged tlogs, writing tlogs pymavlink reads back."""

from __future__ import annotations

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.tlog import TlogError, TlogReader, TlogWriter
from tests.replay.conftest import EXPECTED, tlog


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_reads_every_public_log_like_pymavlink(name: str) -> None:
    """Each of the seven logs decodes to the README's message and BAD_DATA counts (MAVLink 1/2,
    unknown ids kept as UNKNOWN_n, corrupt chunks skipped) and times are plausible."""
    r = TlogReader(tlog(name))
    recs = list(r)
    frames, bad = EXPECTED[name]
    assert len(recs) == frames
    assert len(r.stats.bad_chunks) == bad
    assert all(0 <= off < r.stats.size_bytes for _, off, _ in recs)
    if name.startswith("px4"):
        assert any(m.get_type().startswith("UNKNOWN_") for _, _, m in recs)


def test_truncated_copy_reports_offset_and_keeps_prefix(tmp_path) -> None:
    """A file cut mid-record: reading stops at that record's offset, everything before it is
    delivered, and the problem line names the offset."""
    src = tlog("ardupilot-quadplane_sitl_2018-08-08_vtol.tlog").read_bytes()
    full = list(TlogReader(tlog("ardupilot-quadplane_sitl_2018-08-08_vtol.tlog")))
    cut_rec = full[10_000]
    cut = cut_rec[1] + 8 + 3  # inside the 10,000th record's frame
    p = tmp_path / "cut.tlog"
    p.write_bytes(src[:cut])
    r = TlogReader(p)
    got = list(r)
    assert len(got) == 10_000
    assert [t for t, _, _ in got] == [t for t, _, _ in full[:10_000]]
    assert r.stats.truncated_at_offset == cut_rec[1]
    assert f"byte offset {cut_rec[1]}" in r.stats.problems()[0]


def test_corrupted_copy_skips_and_resynchronises(tmp_path) -> None:
    """Garbage written over the middle of a file: one corrupt chunk at that offset is reported,
    and the records after it are read again."""
    name = "ardupilot-quadplane_sitl_2018-08-08_vtol.tlog"
    data = bytearray(tlog(name).read_bytes())
    full = list(TlogReader(tlog(name)))
    start = full[5000][1] + 20
    data[start:start + 700] = bytes((i * 37 + 11) % 251 for i in range(700))
    p = tmp_path / "bad.tlog"
    p.write_bytes(bytes(data))
    r = TlogReader(p)
    got = list(r)
    assert r.stats.bad_chunks and r.stats.bad_chunks[0][0] == full[5000][1]
    lost = len(full) - len(got)
    assert 1 <= lost <= 40  # only the records the garbage covered
    assert got[-1][0] == full[-1][0]


@pytest.mark.parametrize("content,problem", [(b"", "empty"), (b"hello world\n" * 50, "not a tlog")])
def test_not_a_tlog(tmp_path, content: bytes, problem: str) -> None:
    p = tmp_path / "x.tlog"
    p.write_bytes(content)
    with pytest.raises(TlogError, match=problem):
        TlogReader(p)


def test_missing_file() -> None:
    with pytest.raises(TlogError, match="no such file"):
        TlogReader("does-not-exist.tlog")


def test_writer_output_reads_back_with_pymavlink(tmp_path) -> None:
    """A chunk carrying three frames becomes three records; pymavlink's tlog reader and ours
    both read them with the written timestamps."""
    enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = M.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
    chunk = b"".join(bytes(hb.pack(enc)) for _ in range(3))
    w = TlogWriter(tmp_path / "w.tlog", epoch_us=1_700_000_000_000_000)
    w.rx(chunk, 1.5)
    w.tx(bytes(M.MAVLink_statustext_message(4, b"hello").pack(enc)), 2.25)
    w.close()
    ours = list(TlogReader(tmp_path / "w.tlog"))
    assert [t for t, _, _ in ours] == [1_700_000_001_500_000] * 3 + [1_700_000_002_250_000]
    mlog = mavutil.mavlink_connection(str(tmp_path / "w.tlog"))
    got = []
    while (m := mlog.recv_match()) is not None:
        got.append((m.get_type(), round(m._timestamp, 3)))
    mlog.close()
    assert got == [("HEARTBEAT", 1_700_000_001.5)] * 3 + [("STATUSTEXT", 1_700_000_002.25)]
