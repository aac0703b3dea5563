"""Issue 14: STATUSTEXT longer than 50 bytes goes out as MAVLink 2 chunks (id / chunk_seq),
checked on real pymavlink bytes: encoded, parsed back, and reassembled as a receiver does."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as M

from companion.report import statustexts


def _wire(msgs) -> list:
    """Encode with pymavlink (MAVLink 2) and parse the bytes back."""
    enc = M.MAVLink(None, srcSystem=1, srcComponent=191)
    dec = M.MAVLink(None)
    out = []
    for m in msgs:
        for r in dec.parse_buffer(m.pack(enc)) or []:
            out.append(r)
    return out


def _reassemble(msgs) -> str:
    parts = sorted(msgs, key=lambda m: m.chunk_seq)
    assert len({m.id for m in parts}) == 1
    return "".join(m.text for m in parts)


def test_a_short_text_is_one_message_with_id_0() -> None:
    got = _wire(statustexts(M.MAV_SEVERITY_INFO, "evoguard: control handed back"))
    assert len(got) == 1 and got[0].id == 0 and got[0].text == "evoguard: control handed back"


def test_a_long_text_arrives_whole() -> None:
    text = ("evoguard: stopping while a conflict is active: handed to LOITER, not AUTO "
            "(A00001 at 240 m, conflict in 6.1 s)")
    got = _wire(statustexts(M.MAV_SEVERITY_WARNING, text))
    assert len(got) == 3
    assert [m.chunk_seq for m in got] == [0, 1, 2]
    assert all(m.id != 0 for m in got)
    assert _reassemble(got) == text
    assert len(got[-1].text) < 50  # the NUL-terminated last chunk tells a receiver it is done


def test_a_multiple_of_50_bytes_ends_with_an_empty_chunk() -> None:
    text = "x" * 100
    got = _wire(statustexts(M.MAV_SEVERITY_INFO, text))
    assert [len(m.text) for m in got] == [50, 50, 0]
    assert _reassemble(got) == text


def test_two_long_texts_have_different_ids() -> None:
    a = statustexts(M.MAV_SEVERITY_INFO, "a" * 60)
    b = statustexts(M.MAV_SEVERITY_INFO, "b" * 60)
    assert a[0].id != b[0].id
