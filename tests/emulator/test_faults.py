"""The emulator's fault layer: SPEC grammar, seeded byte faults, damaged-frame accounting."""

from __future__ import annotations

import numpy as np
import pytest

from pdfs_host.emulator.faults import FaultSpec, LinkFaults, TimedFaults, SPEC_HELP
from pdfs_host.errors import PdfsError
from pdfs_host.protocol import FrameDecoder, encode_frame


def _stream(n_frames: int, start_seq: int = 0) -> bytes:
    """Telemetry-sized frames with distinct payloads (as the board's stream is)."""
    out = bytearray()
    for i in range(n_frames):
        payload = (start_seq + i).to_bytes(4, "little") + bytes((i * 7 + k) % 256 for k in range(44))
        out += encode_frame(0x82, (start_seq + i) % 256, payload)
    return bytes(out)


def test_parse_full_grammar():
    spec = FaultSpec.parse("corrupt=1e-3,drop=1e-4,stall=5:2,imu_fail=8,reset=12")
    rates = {(r.kind, r.direction): r.rate for r in spec.rates}
    assert rates == {("corrupt", "rx"): 1e-3, ("corrupt", "tx"): 1e-3,
                     ("drop", "rx"): 1e-4, ("drop", "tx"): 1e-4}
    timed = [(t.kind, t.at, t.duration) for t in spec.timed]
    assert timed == [("stall", 5.0, 2.0), ("imu_fail", 8.0, None), ("reset", 12.0, None)]


def test_parse_directions_windows_and_durations():
    spec = FaultSpec.parse(" corrupt_tx=0.01@2:3 , power_hang=1:0.5, fw_stall=4:2.5, brownout=3 ")
    (r,) = spec.rates
    assert (r.kind, r.direction, r.rate, r.window) == ("corrupt", "tx", 0.01, (2.0, 3.0))
    assert not r.active(None) and not r.active(1.99) and r.active(2.0) and r.active(4.99) and not r.active(5.0)
    assert [(t.kind, t.at, t.duration) for t in spec.timed] == [
        ("power_hang", 1.0, 0.5), ("brownout", 3.0, None), ("fw_stall", 4.0, 2.5)]
    assert FaultSpec.parse("").empty and FaultSpec.parse(None).empty


@pytest.mark.parametrize("bad, words", [
    ("corrupt", "NAME=VALUE"),
    ("corupt=1e-3", "unknown fault 'corupt'"),
    ("corrupt=abc", "not a number"),
    ("corrupt=1.5", "probability"),
    ("corrupt=nan", "not finite"),
    ("stall=5", "T:D"),
    ("stall=5:0", "must be > 0"),
    ("reset=3:1", "expected T"),
    ("imu_fail=-1", ">= 0"),
    ("corrupt=1e-3,corrupt_tx=1e-2", "given twice"),
])
def test_parse_errors_name_the_item(bad, words):
    with pytest.raises(PdfsError) as exc:
        FaultSpec.parse(bad)
    text = str(exc.value)
    assert words in text and "pdfs emulate --help" in text


def test_help_text_documents_every_fault():
    for name in ("corrupt=", "drop=", "_rx", "_tx", "stall=", "imu_fail=", "imu_hang=", "power_fail=",
                 "power_hang=", "reset=", "brownout=", "fw_stall=", "cpu_fault=", "@"):
        assert name in SPEC_HELP


def test_no_faults_is_identity():
    link = LinkFaults(FaultSpec(), seed=1)
    data = _stream(50)
    assert link.process("tx", data, None) == data
    assert link.counts.damaged_frames_tx == 0


def _run(spec_text: str, seed: int, data: bytes, pieces: int = 37) -> tuple[bytes, LinkFaults]:
    link = LinkFaults(FaultSpec.parse(spec_text), seed=seed)
    out = bytearray()
    step = max(1, len(data) // pieces)
    for i in range(0, len(data), step):
        out += link.process("tx", data[i:i + step], trial_time=1.0)
    return bytes(out), link


def test_same_seed_same_faults_other_seed_other_faults():
    data = _stream(2000)
    a, la = _run("corrupt=1e-3,drop=1e-3", 7, data)
    b, lb = _run("corrupt=1e-3,drop=1e-3", 7, data, pieces=91)   # chunking does not matter
    c, _ = _run("corrupt=1e-3,drop=1e-3", 8, data)
    assert a == b and la.counts.as_dict() == lb.counts.as_dict()
    assert a != c


def test_streams_are_independent_per_fault():
    data = _stream(2000)
    only_corrupt, l1 = _run("corrupt_tx=1e-3", 3, data)
    both, l2 = _run("corrupt_tx=1e-3,drop_rx=0.1", 3, data)   # an rx fault leaves tx draws alone
    assert only_corrupt == both
    assert l1.counts.corrupted_bytes_tx == l2.counts.corrupted_bytes_tx


def test_rates_match_their_probability():
    data = _stream(4000)              # ~220 kB
    out, link = _run("corrupt_tx=2e-3", 11, data)
    n = len(data)
    c = link.counts.corrupted_bytes_tx
    assert abs(c - 2e-3 * n) < 5 * np.sqrt(2e-3 * n)
    assert sum(x != y for x, y in zip(out, data)) == c      # each counted corruption changed its byte
    _, link = _run("drop_tx=1e-3", 12, data)
    d = link.counts.dropped_bytes_tx
    assert abs(d - 1e-3 * n) < 5 * np.sqrt(1e-3 * n)


@pytest.mark.parametrize("spec", ["corrupt_tx=3e-3", "drop_tx=3e-3", "corrupt_tx=2e-3,drop_tx=2e-3"])
def test_damaged_frames_equal_what_the_host_decoder_rejects(spec):
    """Every damaged frame the fault layer counts is one CRC/framing error at the host, and
    every frame the host accepts is one the board sent (no corrupt frame passes)."""
    sent = _stream(3000)
    out, link = _run(spec, 5, sent)
    dec = FrameDecoder()
    frames = dec.feed(out)
    assert link.counts.damaged_frames_tx > 20
    assert dec.crc_errors + dec.framing_errors == link.counts.damaged_frames_tx
    good = set(FrameDecoder().feed(sent))
    assert all(f in good for f in frames)


def test_stall_loses_board_bytes_and_counts_the_cut_frames():
    sent = _stream(10)
    link = LinkFaults(FaultSpec.parse("stall=1:1"), seed=0)
    a = link.process("tx", sent[:100], 0.5)
    link.stalled = True
    b = link.process("tx", sent[100:300], 1.2)
    link.stalled = False
    c = link.process("tx", sent[300:], 2.5)
    assert b == b"" and link.counts.stall_lost_bytes_tx == 200
    dec = FrameDecoder()
    frames = dec.feed(a + c)
    assert dec.crc_errors + dec.framing_errors == link.counts.damaged_frames_tx == 1
    # 55-byte frames: 0 arrives whole; 1 (cut) and 5 (cut) merge into one damaged piece;
    # 2, 3, 4 are lost whole (the host sees a sequence gap, not an error); 6..9 arrive
    assert all(len(f) == 54 for f in sent.split(b"\x00")[:-1])
    assert [f.seq for f in frames] == [0, 6, 7, 8, 9]


def test_timed_faults_fire_once_per_trial():
    timed = TimedFaults(FaultSpec.parse("imu_fail=2,reset=5"))
    assert timed.due(10.0) == []                # not armed: no trial
    timed.arm()
    assert timed.due(1.9) == []
    assert [f.kind for f in timed.due(2.0)] == ["imu_fail"]
    assert timed.due(3.0) == []
    assert timed.next_due_in == 5.0
    timed.disarm()                              # the trial ended before 5 s
    assert timed.due(6.0) == []
    timed.arm()                                 # next trial: armed again
    assert [f.kind for f in timed.due(9.0)] == ["imu_fail", "reset"]
    timed.schedule_restore(4.0, "imu")
    assert timed.restores(3.9) == [] and timed.restores(4.0) == ["imu"]
