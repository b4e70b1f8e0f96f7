#!/usr/bin/env python3
"""Generate spec/vectors/protocol_v2.json, the protocol v2 test vectors shared by the
Python host (tests/host/) and the firmware's C tests, from the Python encoder in
host/pdfs_host/protocol/. Format: the end of docs/protocol.md.

Every expectation below is also written out by hand (CRC check value, COBS examples from
the COBS paper, error kinds of the bad frames) and checked against the encoder/decoder
before the file is written: the generator refuses to emit vectors it cannot confirm.
The `exchanges` (conversations with a freshly booted board, one rule of docs/protocol.md
each) state what the spec says the board answers; their frames are checked here, their
answers by the conformance suite against the emulator (tests/conformance/).

    .venv/bin/python scripts/gen_protocol_vectors.py            # write the file
    .venv/bin/python scripts/gen_protocol_vectors.py --check    # exit 1 if it is stale
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "core"), str(ROOT / "host")]

from pdfs_host.protocol import cobs  # noqa: E402
from pdfs_host.protocol import messages as m  # noqa: E402
from pdfs_host.protocol.crc import crc16  # noqa: E402
from pdfs_host.protocol.framing import FrameDecoder, encode_frame  # noqa: E402

OUT = ROOT / "spec" / "vectors" / "protocol_v2.json"
VERSION = 2


def crc_vectors() -> list[dict]:
    known = {b"123456789": 0x29B1, b"": 0xFFFF}  # CCITT-FALSE check value; init on empty
    data = [b"123456789", b"", b"\x00", b"\xff", b"\x00\x00\x00\x00", b"\xff" * 4,
            bytes(range(256)), b"\x01\x82\x00"]
    out = []
    for d in data:
        c = crc16(d)
        if d in known and known[d] != c:
            raise SystemExit(f"crc16({d!r}) = {c:#06x}, expected {known[d]:#06x}")
        out.append({"data_hex": d.hex(), "crc": c})
    return out


def cobs_vectors() -> list[dict]:
    # Examples as published (Cheshire & Baker 1999; Wikipedia's COBS table).
    known = {
        b"": b"\x01",
        b"\x00": b"\x01\x01",
        b"\x00\x00": b"\x01\x01\x01",
        b"\x11\x22\x00\x33": b"\x03\x11\x22\x02\x33",
        b"\x11\x22\x33\x44": b"\x05\x11\x22\x33\x44",
        b"\x11\x00\x00\x00": b"\x02\x11\x01\x01\x01",
        bytes(range(1, 255)): b"\xff" + bytes(range(1, 255)) + b"\x01",
        bytes(range(0, 255)): b"\x01\xff" + bytes(range(1, 255)) + b"\x01",
        bytes(range(1, 256)): b"\xff" + bytes(range(1, 255)) + b"\x02\xff",
        bytes(range(2, 256)) + b"\x00": b"\xff" + bytes(range(2, 256)) + b"\x01\x01",
        bytes(range(3, 256)) + b"\x00\x01": b"\xfe" + bytes(range(3, 256)) + b"\x02\x01",
    }
    out = []
    for raw, enc in known.items():
        got = cobs.encode(raw)
        if got != enc:
            raise SystemExit(f"cobs.encode({raw[:8].hex()}...) = {got[:8].hex()}..., expected {enc[:8].hex()}...")
        if cobs.decode(got) != raw:
            raise SystemExit("cobs round trip failed")
        out.append({"raw_hex": raw.hex(), "encoded_hex": enc.hex()})
    return out


def sample_messages() -> list[tuple[str, int, m.Message]]:
    blob_piece = bytes((i * 37) % 256 for i in range(200))  # contains zeros (i = 0, ...)
    return [
        ("hello", 0, m.Hello()),
        ("ping", 1, m.Ping()),
        ("set_gait", 2, m.SetGait(freq_mhz=2500, amp_cdeg=2000, bias_cdeg=-500)),
        ("set_action", 3, m.SetAction(action=(10000, -10000, 0))),
        ("start_trial_onboard", 4, m.StartTrial(mode=2, flags=0, target_x_mm=1500, target_y_mm=-250,
                                                horizon_ms=30000, freq_mhz=0, amp_cdeg=0, bias_cdeg=0)),
        ("start_trial_open_loop", 5, m.StartTrial(mode=0, flags=0, target_x_mm=-1200, target_y_mm=3400,
                                                  horizon_ms=120000, freq_mhz=3000, amp_cdeg=2500,
                                                  bias_cdeg=1000)),
        ("stop", 6, m.Stop(reason=1)),
        ("pos_fix", 7, m.PosFix(x_0p1mm=12345, y_0p1mm=-67890, yaw_1e4rad=-31416, age_ms=35)),
        ("param_get", 8, m.ParamGet(id=15)),
        ("param_set", 9, m.ParamSet(id=5, value=-10.25)),
        ("policy_begin", 10, m.PolicyBegin(size=9876, crc32=0xDEADBEEF)),
        ("policy_chunk_full", 11, m.PolicyChunk(offset=200, data=blob_piece)),
        ("policy_chunk_one_byte", 12, m.PolicyChunk(offset=9875, data=b"\x00")),
        ("policy_commit", 13, m.PolicyCommit()),
        ("policy_revert", 14, m.PolicyRevert()),
        ("reboot", 255, m.Reboot()),
        ("get_health", 15, m.GetHealth()),
        ("ack", 0, m.Ack(req_type=0x03, req_seq=2)),
        ("info_sim", 1, m.Info(req_type=0x01, req_seq=0, proto_version=2, fw_major=1, fw_minor=2,
                               fw_patch=3, reset_reason=2, state=0, build_id="a1b2c3d-sim",
                               spec_id="obs_v1", policy_hash=bytes.fromhex("0011223344556677"),
                               policy_crc32=0x89ABCDEF, policy_source=1, n_layers=3,
                               dims=(12, 64, 64, 3), baud=115200, telemetry_hz=100,
                               accel_lsb_per_g=16384, gyro_lsb_per_dps_x10=1310,
                               uptime_ms=123456789, max_policy_bytes=16384,
                               tx_dropped=(1, 2, 3, 65536), rx_crc_errors=4, rx_framing_errors=5,
                               rx_seq_gaps=6, rx_seq_behind=7, rx_retries=8,
                               rx_overflow_bytes=0xFFFFFFFF)),
        ("telemetry", 2, m.Telemetry(t_us=4_000_000_000, tel_seq=70000, accel=(-16384, 120, 0),
                                     gyro=(-32768, 32767, 131), bus_mv=7400, current_0p1ma=-12000,
                                     power_mw=65535, setpoint_cdeg=(-4500, 0, 4500), freq_mhz=3000,
                                     amp_cdeg=2000, bias_cdeg=-1000, action=(127, -127, 0),
                                     state=1, flags=0x0641, tel_dropped=65535, cycle=42)),
        ("param_value", 3, m.ParamValue(req_type=0x09, req_seq=9, id=5, value=-10.25, min=-20.0,
                                        max=20.0)),
        ("event_trial_ended", 4, m.Event(t_us=30_010_000, code=2, value=2)),
        ("event_rx_overflow", 5, m.Event(t_us=1, code=9, value=-1)),
        ("cycle", 6, m.Cycle(t_us=5_000_000, cycle=7, decided_by=0,
                             obs=(1.5, -0.25, 0.125, 0.0, -0.5, 29.75, 2.5, 1.0, -1.0, 0.0625,
                                  0.3125, 2.0),
                             action=(-3333, 5000, 10000), freq_mhz=2333, amp_cdeg=2500,
                             bias_cdeg=1000)),
        ("health_after_fault", 9, m.Health(req_type=0x10, req_seq=15, clock_source=2, clock_flags=3,
                                           sysclk_hz=16_000_000, hclk_hz=16_000_000, pclk1_hz=16_000_000,
                                           pclk2_hz=16_000_000, target="blackpill_f411ce", mcu="STM32F411CE",
                                           fault_count=2, fault_exception=5, fault_pc=0x0800_12F2,
                                           fault_lr=0x0800_120D, fault_psr=0x6100_0000, fault_cfsr=0x8200,
                                           fault_hfsr=0, fault_mmfar=0, fault_bfar=0xCCCC_CCC0,
                                           fault_uptime_ms=123_456)),
        ("event_fault", 10, m.Event(t_us=2_000, code=10, value=5)),
        ("nack_range", 7, m.Nack(req_type=0x03, req_seq=2, error=4, detail=1)),
        ("nack_policy_spec", 8, m.Nack(req_type=0x0C, req_seq=13, error=9, detail=0)),
        ("nack_offset_expected", 9, m.Nack(req_type=0x0B, req_seq=12, error=15, detail=9800)),
    ]


def frame_vectors() -> list[dict]:
    out = []
    seen: set[int] = set()
    dec = FrameDecoder()
    for name, seq, msg in sample_messages():
        wire = msg.encode(seq)
        frames = dec.feed(wire)
        if len(frames) != 1 or m.decode_message(frames[0]) != msg:
            raise SystemExit(f"{name}: round trip failed")
        seen.add(msg.TYPE)
        out.append({"name": name, "type": msg.TYPE, "seq": seq,
                    "payload_hex": msg.encode_payload().hex(), "wire_hex": wire.hex(),
                    "fields": msg.to_fields()})
    missing = set(m.MESSAGES) - seen
    if missing:
        raise SystemExit(f"no vector for message types {sorted(missing)}")
    return out


def bad_vectors() -> list[dict]:
    good_a = m.Ping().encode(20)
    good_b = m.Ack(req_type=2, req_seq=20).encode(21)
    tel = next(msg for name, _, msg in sample_messages() if name == "telemetry").encode(2)
    # (name, wire, expected error, crc_errors, framing_errors, valid frames [(type, seq)])
    flip = bytearray(tel)
    flip[10] ^= 0x04                                    # one bit in the payload
    crc_flip = bytearray(good_b)
    crc_flip[-2] ^= 0x80                                # one bit in the CRC
    body = bytes([1, 0x80, 21, 2, 20])
    bad_code = bytes([0x09]) + body[:3] + b"\x00"       # COBS block runs past the delimiter
    short_body = cobs.encode(b"\x01\x02\x03") + b"\x00"  # 3-byte body: below the minimum of 5
    long_body = b"\x01" * 300 + b"\x00"                 # no valid frame is that long
    cases = [
        ("bit_flip_payload", bytes(flip), "crc_error", 1, 0, []),
        ("bit_flip_crc", bytes(crc_flip), "crc_error", 1, 0, []),
        ("cobs_overrun", bad_code, "framing_error", 0, 1, []),
        ("body_too_short", short_body, "framing_error", 0, 1, []),
        ("too_long_without_delimiter", long_body + good_a, "framing_error", 0, 1, [(0x02, 20)]),
        ("garbage_then_valid", bytes([0x06, 0x55, 0xAA, 0x13, 0x37, 0x99, 0x00]) + good_a, "crc_error", 1, 0,
         [(0x02, 20)]),
        ("garbage_no_delimiter_then_valid", bytes([0x42, 0x42]) + good_a + good_b, "framing_error",
         0, 1, [(0x80, 21)]),
        ("truncated_then_valid", tel[:30] + b"\x00" + good_a, "framing_error", 0, 1, [(0x02, 20)]),
        ("idle_delimiters_are_not_errors", b"\x00\x00" + good_a + b"\x00", "none", 0, 0,
         [(0x02, 20)]),
        ("wrong_version", encode_frame(0x02, 30, b"", ver=1), "E_PROTO_VERSION", 0, 0, [(0x02, 30)]),
        ("future_version", encode_frame(0x02, 35, b"", ver=3), "E_PROTO_VERSION", 0, 0, [(0x02, 35)]),
        ("unknown_type", encode_frame(0x3F, 31, b""), "E_UNKNOWN_TYPE", 0, 0, [(0x3F, 31)]),
        ("bad_length", encode_frame(0x03, 32, b"\x01\x02\x03"), "E_BAD_LENGTH", 0, 0, [(0x03, 32)]),
        # a device-to-host type sent to the device: not a type it takes, whatever its length
        ("device_type_to_device", encode_frame(0x81, 33, bytes(70)), "E_UNKNOWN_TYPE", 0, 0, [(0x81, 33)]),
        ("unknown_type_bad_length", encode_frame(0x20, 36, bytes(3)), "E_UNKNOWN_TYPE", 0, 0, [(0x20, 36)]),
        ("wrong_version_before_type", encode_frame(0x3F, 37, b"", ver=1), "E_PROTO_VERSION", 0, 0,
         [(0x3F, 37)]),
        ("chunk_without_data", encode_frame(0x0B, 34, bytes(4)), "E_BAD_LENGTH", 0, 0, [(0x0B, 34)]),
    ]
    out = []
    for name, wire, err, n_crc, n_framing, valid in cases:
        dec = FrameDecoder()
        frames = []
        for b in wire:  # byte by byte, as a UART interrupt would
            frames += dec.feed(bytes([b]))
        got_valid = [(f.type, f.seq) for f in frames]
        msg_errors = [e.code.name for e in map(m.request_error, frames) if e is not None]
        kind = ("crc_error" if dec.crc_errors and (not dec.framing_errors or err == "crc_error")
                else "framing_error" if dec.framing_errors
                else msg_errors[0] if msg_errors else "none")
        if (dec.crc_errors, dec.framing_errors, got_valid, kind) != (n_crc, n_framing, valid, err):
            raise SystemExit(f"bad frame {name}: decoder gave crc={dec.crc_errors} framing="
                             f"{dec.framing_errors} frames={got_valid} kind={kind}, expected "
                             f"{n_crc}/{n_framing}/{valid}/{err}")
        out.append({"name": name, "wire_hex": wire.hex(), "error": err, "crc_errors": n_crc,
                    "framing_errors": n_framing,
                    "frames": [{"type": t, "seq": s} for t, s in valid]})
    return out


# ------------------------------------------------------------------ exchanges

def _nack(error: str, detail: int = 0) -> dict:
    return {"type": "NACK", "error": error, "detail": detail}


ACK = {"type": "ACK"}
NONE = {"type": "none"}
INFO = {"type": "INFO"}


def _open_loop(horizon_ms: int = 60000, flags: int = 0) -> m.StartTrial:
    return m.StartTrial(mode=0, flags=flags, target_x_mm=1000, target_y_mm=0, horizon_ms=horizon_ms,
                        freq_mhz=3000, amp_cdeg=2000, bias_cdeg=0)


def exchange_list() -> list[tuple[str, str, list[tuple[bytes, dict]]]]:
    """(name, protocol.md section, [(host frame on the wire, expected reply)])."""
    gait = m.SetGait(freq_mhz=3000, amp_cdeg=2000, bias_cdeg=0)
    blob_start = bytes(range(1, 11))
    return [
        ("version_nacked_with_the_board_version", "Framing",
         [(m.Ping().encode(1, ver=1), _nack("E_PROTO_VERSION", 2)),
          (m.Ping().encode(2, ver=3), _nack("E_PROTO_VERSION", 2)),
          (m.Ping().encode(3), ACK)]),
        ("device_types_are_unknown_to_the_device", "Framing",
         [(m.Ack(req_type=2, req_seq=0).encode(1), _nack("E_UNKNOWN_TYPE")),
          (encode_frame(0x81, 2, bytes(72)), _nack("E_UNKNOWN_TYPE"))]),
        ("checks_version_then_type_then_length", "Replies",
         [(encode_frame(0x3F, 1, b"xyz", ver=1), _nack("E_PROTO_VERSION", 2)),
          (encode_frame(0x3F, 2, b"xyz"), _nack("E_UNKNOWN_TYPE")),
          (encode_frame(0x03, 3, b"\x01\x02\x03"), _nack("E_BAD_LENGTH")),
          (encode_frame(0x02, 4, b"\x00"), _nack("E_BAD_LENGTH"))]),
        ("range_detail_is_the_field_index", "Replies",
         [(m.SetGait(freq_mhz=999, amp_cdeg=2000, bias_cdeg=0).encode(1), _nack("E_RANGE", 0)),
          (m.SetGait(freq_mhz=3000, amp_cdeg=3001, bias_cdeg=0).encode(2), _nack("E_RANGE", 1)),
          (m.SetGait(freq_mhz=3000, amp_cdeg=2000, bias_cdeg=-1001).encode(3), _nack("E_RANGE", 2)),
          (m.SetAction(action=(0, 0, 10001)).encode(4), _nack("E_RANGE", 2)),
          (_open_loop(flags=1).encode(5), _nack("E_RANGE", 1)),
          (_open_loop(horizon_ms=999).encode(6), _nack("E_RANGE", 4)),
          (m.ParamSet(id=15, value=float("nan")).encode(7), _nack("E_RANGE", 1)),
          (m.ParamSet(id=15, value=float("inf")).encode(8), _nack("E_RANGE", 1))]),
        ("values_before_state", "Replies",
         [(m.SetAction(action=(10001, 0, 0)).encode(1), _nack("E_RANGE", 0)),
          (m.SetAction(action=(0, 0, 0)).encode(2), _nack("E_STATE")),
          (_open_loop().encode(3), ACK),
          (m.ParamSet(id=15, value=10.0).encode(4), _nack("E_RANGE", 1)),
          (m.ParamSet(id=99, value=1.0).encode(5), _nack("E_UNKNOWN_PARAM")),
          (m.ParamSet(id=15, value=800.0).encode(6), _nack("E_STATE")),
          (m.PolicyBegin(size=16385, crc32=0).encode(7), _nack("E_POLICY_TOO_LARGE")),
          (m.PolicyBegin(size=1000, crc32=0).encode(8), _nack("E_STATE")),
          (m.PolicyRevert().encode(9), _nack("E_STATE")),
          (_open_loop().encode(10), _nack("E_STATE")),
          (m.Stop(reason=0).encode(11), ACK)]),
        ("a_retry_is_answered_without_acting_twice", "Retries",
         [(_open_loop().encode(1), ACK),
          (_open_loop().encode(1), ACK),               # the same frame: the same ACK, one trial
          (_open_loop().encode(2), _nack("E_STATE")),  # a new seq: a new command
          (m.Stop(reason=0).encode(3), ACK)]),
        ("stop_acks_when_idle", "Host to device",
         [(m.Stop(reason=7).encode(1), ACK)]),
        ("pos_fix_has_no_reply", "Host to device",
         [(m.PosFix(x_0p1mm=1, y_0p1mm=2, yaw_1e4rad=3, age_ms=0).encode(1), NONE),
          (encode_frame(0x07, 2, bytes(11)), _nack("E_BAD_LENGTH"))]),
        ("param_set_rounds_integer_parameters", "Host to device",
         [(m.ParamSet(id=15, value=1500.4).encode(1), {"type": "PARAM_VALUE", "value": 1500.0}),
          (m.ParamSet(id=15, value=1500.6).encode(2), {"type": "PARAM_VALUE", "value": 1501.0}),
          (m.ParamSet(id=15, value=199.6).encode(3), _nack("E_RANGE", 1)),
          (m.ParamGet(id=0).encode(4), _nack("E_UNKNOWN_PARAM"))]),
        ("set_gait_outside_a_trial_is_acked", "Host to device",
         [(gait.encode(1), ACK), (m.Stop(reason=0).encode(2), ACK)]),
        ("policy_upload_rules", "Host to device",
         [(m.PolicyCommit().encode(1), _nack("E_STATE")),
          (m.PolicyChunk(offset=0, data=blob_start).encode(2), _nack("E_STATE")),
          (m.PolicyBegin(size=0, crc32=0).encode(3), _nack("E_POLICY_TRUNCATED")),
          (m.PolicyBegin(size=67, crc32=0).encode(4), _nack("E_POLICY_TRUNCATED")),
          (m.PolicyBegin(size=1000, crc32=0).encode(5), ACK),
          (m.PolicyChunk(offset=4, data=blob_start).encode(6), _nack("E_OFFSET", 0)),
          (m.PolicyChunk(offset=0, data=blob_start).encode(7), ACK),
          (m.PolicyChunk(offset=100, data=blob_start).encode(8), _nack("E_OFFSET", 10)),
          (m.PolicyChunk(offset=995, data=blob_start).encode(9), _nack("E_OFFSET", 10)),
          (m.PolicyBegin(size=1000, crc32=0).encode(10), ACK),  # a second BEGIN restarts
          (m.PolicyChunk(offset=10, data=blob_start).encode(11), _nack("E_OFFSET", 0)),
          (m.PolicyCommit().encode(12), _nack("E_POLICY_TRUNCATED")),
          (m.PolicyChunk(offset=0, data=blob_start).encode(13), _nack("E_STATE"))]),
        ("hello_is_answered_afresh", "Retries",
         [(m.Hello().encode(1), INFO), (m.Hello().encode(1), INFO)]),
    ]


def exchange_vectors() -> list[dict]:
    out = []
    for name, section, steps in exchange_list():
        for wire, expect in steps:
            frames = FrameDecoder().feed(wire)
            if len(frames) != 1:
                raise SystemExit(f"exchange {name}: a step is not one frame")
        out.append({"name": name, "section": section,
                    "steps": [{"send_hex": w.hex(), "expect": e} for w, e in steps]})
    return out


def build() -> dict:
    return {
        "version": VERSION,
        "generator": "scripts/gen_protocol_vectors.py (host/pdfs_host/protocol)",
        "crc16": crc_vectors(),
        "cobs": cobs_vectors(),
        "frames": frame_vectors(),
        "bad_frames": bad_vectors(),
        "exchanges": exchange_vectors(),
    }


def render() -> str:
    return json.dumps(build(), indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the file differs from what would be written")
    ap.add_argument("-o", "--output", default=str(OUT))
    args = ap.parse_args(argv)
    text = render()
    path = Path(args.output)
    if args.check:
        if not path.exists() or path.read_text() != text:
            print(f"{path} is stale: run scripts/gen_protocol_vectors.py", file=sys.stderr)
            return 1
        return 0
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
