"""Protocol conformance, over the wire against the emulator (the firmware's own C): one test
per rule of docs/protocol.md, named after the section it checks (pymavlink's wire tests are
the model). The shared vectors' `exchanges` (spec/vectors/protocol_v2.json) are played here
step by step, each against a freshly rebooted board; the rules that need time (failsafes,
counters, fixes) are written out below."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pdfs_host.protocol import codes
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.codes import ErrorCode, EventCode, Flag, State
from pdfs_host.protocol.framing import PROTOCOL_VERSION, FrameDecoder

ROOT = Path(__file__).resolve().parents[2]
VECTORS = json.loads((ROOT / "spec" / "vectors" / "protocol_v2.json").read_text())
REPLY_CLASSES = {"ACK": m.Ack, "NACK": m.Nack, "INFO": m.Info, "PARAM_VALUE": m.ParamValue}

pytestmark = pytest.mark.slow


def _check(step: int, got, expect: dict) -> None:
    where = f"step {step}: expected {expect}, got {got}"
    if expect["type"] == "none":
        assert got is None, where
        return
    assert isinstance(got, REPLY_CLASSES[expect["type"]]), where
    if expect["type"] == "NACK":
        assert (ErrorCode(got.error).name, got.detail) == (expect["error"], expect["detail"]), where
    if expect["type"] == "PARAM_VALUE":
        assert got.value == expect["value"], where


@pytest.mark.parametrize("ex", VECTORS["exchanges"], ids=lambda ex: f"{ex['section']}: {ex['name']}")
def test_exchange(board, ex):
    """Each shared exchange: every step answered as the vectors (and the spec) say."""
    for i, step in enumerate(ex["steps"]):
        wire = bytes.fromhex(step["send_hex"])
        (frame,) = FrameDecoder().feed(wire)
        mark = board.send(wire)
        _check(i, board.reply(frame.type, frame.seq, mark, board_s=0.1 if step["expect"]["type"] == "none" else 0.3),
               step["expect"])


# ------------------------------------------------------------------ Framing

def test_framing_boot_is_device_frame_0_after_a_lone_delimiter(board, emulator):
    events = [(s, e) for s, e in board.frames if isinstance(e, m.Event) and e.code == EventCode.BOOT]
    seq, boot = events[-1]
    assert seq == 0                                  # the device's seq restarts at every boot
    capture = emulator.capture.read_bytes()
    wire = m.Event(t_us=boot.t_us, code=boot.code, value=boot.value).encode(0)
    at = capture.rfind(wire)
    assert at > 1 and capture[at - 2:at] == b"\x00\x00"   # the last frame's delimiter, then the lone 0x00


def test_framing_bad_frames_get_no_reply_and_the_board_counts_them(board):
    before = board.info()
    crc_bad = next(v for v in VECTORS["bad_frames"] if v["name"] == "bit_flip_crc")
    cobs_bad = next(v for v in VECTORS["bad_frames"] if v["name"] == "cobs_overrun")
    mark = board.send(bytes.fromhex(crc_bad["wire_hex"]) + bytes.fromhex(cobs_bad["wire_hex"]))
    board.run(0.1)
    assert board.of(m.Nack, mark) == [] and board.of(m.Ack, mark) == []
    after = board.info()
    assert after.rx_crc_errors - before.rx_crc_errors == 1
    assert after.rx_framing_errors - before.rx_framing_errors == 1


def test_framing_host_seq_gaps_and_repeats_are_counted(board):
    before = board.info()
    board.seq = (board.seq + 6) & 0xFF               # 6 host frames "lost"
    seq, r = board.command(m.Ping())
    assert isinstance(r, m.Ack)
    _, r = board.command(m.Ping(), seq=seq)          # the same seq again: a repeat, no gap
    assert isinstance(r, m.Ack)
    after = board.info()
    assert after.rx_seq_gaps - before.rx_seq_gaps == 6
    assert after.rx_seq_behind - before.rx_seq_behind == 1


# ------------------------------------------------------------------ Retries

def test_retries_a_lost_reply_is_recovered_by_the_same_frame(board):
    trial = m.StartTrial(mode=codes.Mode.OPEN_LOOP, flags=0, target_x_mm=1000, target_y_mm=0, horizon_ms=60000,
                         freq_mhz=3000, amp_cdeg=2000, bias_cdeg=0)
    mark = board.mark()
    seq, r = board.command(trial)
    assert isinstance(r, m.Ack)
    board.send(m.PosFix(x_0p1mm=0, y_0p1mm=0, yaw_1e4rad=0, age_ms=0).encode(board.next_seq()))
    _, r2 = board.command(trial, seq=seq)            # as if the first ACK had been lost
    assert r2 == r
    board.run(0.2, keepalive=True)
    assert len([e for e in board.of(m.Event, mark) if e.code == EventCode.TRIAL_STARTED]) == 1
    assert board.info().rx_retries == 1
    board.command(m.Stop(reason=0))


# ------------------------------------------------------------------ Device to host

def test_device_to_host_telemetry_losses_are_exact_under_a_reply_flood(board):
    """The issue's case: 100 PINGs in one write; replies and telemetry are dropped, and
    tel_seq gaps minus tel_dropped growth is 0 (no telemetry lost on the wire), the reply
    drops are in INFO."""
    before = board.info()
    board.run(0.2)
    t0 = board.of(m.Telemetry)[-1]
    seqs = [board.next_seq() for _ in range(100)]
    mark = board.send(b"".join(m.Ping().encode(s) for s in seqs))
    board.run(1.0)
    tel = [t for t in board.of(m.Telemetry, mark)]
    acks = [a for a in board.of(m.Ack, mark) if a.req_type == codes.MsgType.PING and a.req_seq in seqs]
    gaps = sum(b.tel_seq - a.tel_seq - 1 for a, b in zip([t0] + tel, tel))
    assert gaps == tel[-1].tel_dropped - t0.tel_dropped   # every missing sample is a counted drop
    after = board.info()
    assert after.tx_dropped[0] - before.tx_dropped[0] == 100 - len(acks)
    assert after.tx_dropped[3] >= tel[-1].tel_dropped


def test_device_to_host_flags_host_timeout_clears_at_the_next_host_frame(board):
    _, r = board.command(m.SetGait(freq_mhz=3000, amp_cdeg=2000, bias_cdeg=0))
    assert isinstance(r, m.Ack)
    mark = board.mark()
    assert board.event(EventCode.HOST_TIMEOUT, mark, board_s=2.0) is not None
    board.run(0.05)
    assert board.of(m.Telemetry)[-1].flags & Flag.HOST_TIMEOUT
    board.command(m.Ping())
    after = board.mark()
    board.run(0.05)
    assert not board.of(m.Telemetry, after)[-1].flags & Flag.HOST_TIMEOUT


# ------------------------------------------------------------------ Failsafes

def test_failsafes_host_timeout_stops_a_gait_set_outside_a_trial(board):
    _, r = board.command(m.SetGait(freq_mhz=3000, amp_cdeg=2000, bias_cdeg=0))
    assert isinstance(r, m.Ack)
    mark = board.mark()
    board.run(0.7)
    assert board.of(m.Telemetry)[-1].amp_cdeg > 1500          # swimming, outside a trial
    ev = board.event(EventCode.HOST_TIMEOUT, mark, board_s=1.0)
    assert ev is not None
    tel = board.of(m.Telemetry, mark)
    assert all(t.state == State.IDLE for t in tel)
    board.run(0.5)
    last = board.of(m.Telemetry)[-1]
    assert last.amp_cdeg <= 5 and last.state == State.IDLE   # at rest (r < 0.05 deg)
    assert not [e for e in board.of(m.Event, mark) if e.code == EventCode.TRIAL_ENDED]


def test_failsafes_host_timeout_ends_a_trial(board):
    trial = m.StartTrial(mode=codes.Mode.OPEN_LOOP, flags=0, target_x_mm=1000, target_y_mm=0, horizon_ms=60000,
                         freq_mhz=3000, amp_cdeg=2000, bias_cdeg=0)
    mark = board.mark()
    _, r = board.command(trial)
    assert isinstance(r, m.Ack)
    end = board.event(EventCode.TRIAL_ENDED, mark, board_s=2.0)
    assert end is not None and end.value == codes.EndReason.HOST_TIMEOUT
    assert board.event(EventCode.HOST_TIMEOUT, mark, board_s=0.0) is not None


def test_failsafes_stale_fix_holds_the_hosts_action(board):
    board.run(0.2, fixes=(0.0, 0.0, 0.0))
    trial = m.StartTrial(mode=codes.Mode.HOST, flags=0, target_x_mm=1000, target_y_mm=0, horizon_ms=60000,
                         freq_mhz=0, amp_cdeg=0, bias_cdeg=0)
    _, r = board.command(trial)
    assert isinstance(r, m.Ack)
    _, r = board.command(m.SetAction(action=(5000, 0, 0)))
    assert isinstance(r, m.Ack)
    board.run(1.0, fixes=(0.0, 0.0, 0.0))
    mark = board.mark()
    board.run(1.5, keepalive=True)                              # fixes stop, the host lives
    stale = board.event(EventCode.STALE_FIX, mark, board_s=0.0)
    assert stale is not None
    held = [c for c in board.of(m.Cycle, mark) if c.decided_by == codes.DecidedBy.HELD_STALE_FIX]
    assert held and all(c.action[0] == 5000 for c in held)
    _, r = board.command(m.SetAction(action=(-5000, 0, 0)))
    assert isinstance(r, m.Nack) and r.error == ErrorCode.E_FIX_STALE
    assert board.of(m.Telemetry)[-1].flags & Flag.STALE_FIX
    board.command(m.Stop(reason=0))
    board.run(0.6, keepalive=True)
    last = board.of(m.Telemetry)[-1]
    assert last.state == State.IDLE and not last.flags & Flag.STALE_FIX   # no decisions: no flag


# ------------------------------------------------------------------ Position fixes

@pytest.mark.parametrize("age_ms, stale", [(100, False), (700, True)])
def test_position_fixes_age_ms_ages_the_fix(board, age_ms, stale):
    board.send(m.PosFix(x_0p1mm=0, y_0p1mm=0, yaw_1e4rad=0, age_ms=age_ms).encode(board.next_seq()))
    trial = m.StartTrial(mode=codes.Mode.HOST, flags=0, target_x_mm=1000, target_y_mm=0, horizon_ms=60000,
                         freq_mhz=0, amp_cdeg=0, bias_cdeg=0)
    mark = board.mark()
    _, r = board.command(trial)
    assert isinstance(r, m.Ack)
    cyc = board.wait(lambda s, msg: isinstance(msg, m.Cycle), 0.3, mark)
    assert cyc is not None and cyc.cycle == 0
    fix_age = cyc.obs[11]
    assert age_ms / 1000 <= fix_age < age_ms / 1000 + 0.1     # fix_age = t - (arrival - age_ms)
    assert (cyc.decided_by == codes.DecidedBy.HELD_STALE_FIX) == stale
    board.command(m.Stop(reason=0))


# ------------------------------------------------------------------ Host to device

def test_host_to_device_start_trial_is_accepted_during_ramp_down(board):
    trial = m.StartTrial(mode=codes.Mode.OPEN_LOOP, flags=0, target_x_mm=1000, target_y_mm=0, horizon_ms=60000,
                         freq_mhz=3000, amp_cdeg=2000, bias_cdeg=0)
    board.command(trial)
    board.run(0.8, keepalive=True)
    board.command(m.Stop(reason=0))
    mark = board.mark()
    board.run(0.02)
    assert board.of(m.Telemetry, mark)[-1].state == State.RAMP_DOWN
    _, r = board.command(trial)
    assert isinstance(r, m.Ack)
    board.run(0.1, keepalive=True)
    assert board.of(m.Telemetry)[-1].state == State.TRIAL
    board.command(m.Stop(reason=0))


def test_host_to_device_policy_chunk_offset_detail_resumes_an_upload(board):
    """E_OFFSET's detail is where the board stands: a client that resumes from it completes
    the upload of the shipped blob."""
    blob = (ROOT / "models" / "policy.bin").read_bytes()
    import zlib

    _, r = board.command(m.PolicyBegin(size=len(blob), crc32=zlib.crc32(blob)))
    assert isinstance(r, m.Ack)
    off = 0
    skipped = False
    while off < len(blob):
        send_at = off + 200 if (off == 400 and not skipped) else off    # skip a chunk once
        skipped = skipped or send_at != off
        _, r = board.command(m.PolicyChunk(offset=send_at, data=blob[send_at:send_at + 200]))
        if isinstance(r, m.Nack):
            assert r.error == ErrorCode.E_OFFSET and r.detail == off
            continue
        off += len(blob[off:off + 200])
    assert skipped
    _, r = board.command(m.PolicyCommit(), wait_s=3.0)
    assert isinstance(r, m.Ack), r
    info = board.info()
    assert info.policy_source == codes.PolicySource.FLASH and info.policy_crc32 == int.from_bytes(blob[-4:], "little")
    _, r = board.command(m.PolicyRevert(), wait_s=3.0)
    assert isinstance(r, m.Ack)


def test_host_to_device_a_blob_with_a_false_hash_is_refused(board):
    import zlib

    blob = bytearray((ROOT / "models" / "policy.bin").read_bytes())
    blob[24] ^= 0xFF                                           # the hash field
    blob[-4:] = (zlib.crc32(bytes(blob[:-4])) & 0xFFFFFFFF).to_bytes(4, "little")   # CRC resealed
    before = board.info()
    _, r = board.command(m.PolicyBegin(size=len(blob), crc32=zlib.crc32(bytes(blob))))
    assert isinstance(r, m.Ack)
    for off in range(0, len(blob), 200):
        _, r = board.command(m.PolicyChunk(offset=off, data=bytes(blob[off:off + 200])))
        assert isinstance(r, m.Ack)
    _, r = board.command(m.PolicyCommit(), wait_s=3.0)
    assert isinstance(r, m.Nack) and r.error == ErrorCode.E_POLICY_HASH
    after = board.info()
    assert after.policy_hash == before.policy_hash and after.policy_source == before.policy_source


def test_framing_the_board_speaks_protocol_version_2(board):
    assert board.info().proto_version == PROTOCOL_VERSION == 2
