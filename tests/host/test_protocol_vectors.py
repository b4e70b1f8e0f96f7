"""The Python protocol against the shared vectors (spec/vectors/protocol_v2.json), the same
file the firmware's C tests check."""

import json
import random
import subprocess
import sys
from pathlib import Path

import pytest

from pdfs_host.protocol import cobs
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.codes import ErrorCode
from pdfs_host.protocol.crc import crc16, crc16_reference, crc16_reference_update, crc16_update
from pdfs_host.protocol.framing import FrameDecoder

ROOT = Path(__file__).resolve().parents[2]
VECTORS = json.loads((ROOT / "spec" / "vectors" / "protocol_v2.json").read_text())
PROTOCOL_MD = ROOT / "docs" / "protocol.md"


def test_vectors_file_is_current():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "gen_protocol_vectors.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_crc16_check_value_and_vectors():
    assert crc16(b"123456789") == 0x29B1 == crc16_reference(b"123456789")
    for v in VECTORS["crc16"]:
        data = bytes.fromhex(v["data_hex"])
        assert crc16(data) == v["crc"] == crc16_reference(data)


def test_crc16_equals_the_table_reference_on_random_data():
    # crc16 is binascii.crc_hqx; the table loop is the documented definition
    rng = random.Random(20240611)
    for n in list(range(0, 64)) + [rng.randrange(64, 4096) for _ in range(200)]:
        data = rng.randbytes(n)
        assert crc16(data) == crc16_reference(data), n
        start = rng.randrange(0x10000)
        cut = rng.randrange(n + 1)
        # continuing a CRC over a split buffer is the CRC of the whole, in both
        part = crc16_update(crc16_update(start, data[:cut]), data[cut:])
        assert part == crc16_reference_update(start, data) == crc16_update(start, data)
    # bytes-like inputs the decoder hands over
    data = rng.randbytes(300)
    assert crc16(bytearray(data)) == crc16(memoryview(data)) == crc16_reference(data)


@pytest.mark.parametrize("v", VECTORS["cobs"], ids=lambda v: v["raw_hex"][:12] or "empty")
def test_cobs_vectors(v):
    raw, enc = bytes.fromhex(v["raw_hex"]), bytes.fromhex(v["encoded_hex"])
    assert cobs.encode(raw) == enc
    assert cobs.decode(enc) == raw
    assert 0 not in enc


def _decoded(fn, data):
    try:
        return fn(data)
    except cobs.CobsError as exc:
        return f"CobsError: {exc}"


def test_cobs_decode_equals_its_block_by_block_definition():
    """decode's fast path (code bytes only) against decode_blocks, over valid encodings of
    every length class (254-byte runs included) and damaged ones (same bytes, same errors)."""
    rng = random.Random(15)
    damaged = 0
    for _ in range(3000):
        raw = bytes(rng.choice([0, 1, rng.randrange(256)]) for _ in range(rng.randrange(0, 700)))
        enc = cobs.encode(raw)
        assert cobs.decode(enc) == cobs.decode_blocks(enc) == raw
        bad = bytearray(enc)
        bad[rng.randrange(len(bad))] = rng.randrange(256)
        if rng.random() < 0.3:
            del bad[rng.randrange(len(bad)):]
        got = _decoded(cobs.decode, bytes(bad))
        assert got == _decoded(cobs.decode_blocks, bytes(bad))
        damaged += isinstance(got, str)
    assert damaged > 300
    assert _decoded(cobs.decode, b"") == "CobsError: empty COBS block"


def test_every_message_type_has_a_vector():
    assert {v["type"] for v in VECTORS["frames"]} == set(m.MESSAGES)


@pytest.mark.parametrize("v", VECTORS["frames"], ids=lambda v: v["name"])
def test_frame_vectors_decode_and_encode(v):
    wire = bytes.fromhex(v["wire_hex"])
    dec = FrameDecoder()
    frames = dec.feed(wire)
    assert len(frames) == 1 and dec.crc_errors == 0 and dec.framing_errors == 0
    f = frames[0]
    assert (f.type, f.seq, f.payload.hex()) == (v["type"], v["seq"], v["payload_hex"])
    msg = m.decode_message(f)
    assert msg.to_fields() == v["fields"]
    rebuilt = m.MESSAGES[v["type"]].from_fields(v["fields"])
    assert rebuilt.encode(v["seq"]) == wire


@pytest.mark.parametrize("v", VECTORS["bad_frames"], ids=lambda v: v["name"])
def test_bad_frame_vectors(v):
    wire = bytes.fromhex(v["wire_hex"])
    for chunking in ("whole", "bytewise"):
        dec = FrameDecoder()
        if chunking == "whole":
            frames = dec.feed(wire)
        else:
            frames = [f for b in wire for f in dec.feed(bytes([b]))]
        assert dec.crc_errors == v["crc_errors"]
        assert dec.framing_errors == v["framing_errors"]
        assert [{"type": f.type, "seq": f.seq} for f in frames] == v["frames"]
        if v["error"].startswith("E_"):
            # what a board answers the good frame with, in its order of checks
            errors = [e.code.name for e in map(m.request_error, frames) if e is not None]
            assert errors == [v["error"]]
        else:
            for f in frames:  # the frames that survive are valid messages
                m.decode_message(f)


def test_payload_sizes_match_protocol_md():
    sizes = {m.Info: 112, m.Telemetry: 48, m.Cycle: 68, m.StartTrial: 20, m.PosFix: 12,
             m.ParamValue: 16, m.Event: 10, m.Nack: 6, m.Ack: 2, m.SetGait: 6, m.SetAction: 6,
             m.Stop: 1, m.ParamGet: 2, m.ParamSet: 6, m.PolicyBegin: 8, m.Hello: 0}
    for cls, n in sizes.items():
        assert cls.payload_size() == n, cls.__name__
    # link budget of protocol.md: TELEMETRY is 55 bytes on the wire
    tel = next(v for v in VECTORS["frames"] if v["name"] == "telemetry")
    assert len(bytes.fromhex(tel["wire_hex"])) == 55
    # CYCLE: body 3 + 68 + 2 = 73, 74 after COBS, 75 on the wire with the delimiter
    cyc = next(v for v in VECTORS["frames"] if v["name"] == "cycle")
    assert len(bytes.fromhex(cyc["wire_hex"])) == 75


@pytest.mark.parametrize("ex", VECTORS["exchanges"], ids=lambda ex: ex["name"])
def test_exchange_vectors_are_well_formed(ex):
    """Each exchange names a section of protocol.md, and each step is one host frame with an
    expectation the conformance suite can check (tests/conformance plays them on the board)."""
    sections = {line[3:].strip() for line in PROTOCOL_MD.read_text().splitlines() if line.startswith("## ")}
    assert any(s.startswith(ex["section"]) for s in sections), ex["section"]
    assert ex["steps"]
    for step in ex["steps"]:
        frames = FrameDecoder().feed(bytes.fromhex(step["send_hex"]))
        assert len(frames) == 1
        e = step["expect"]
        assert e["type"] in ("ACK", "NACK", "INFO", "PARAM_VALUE", "none")
        if e["type"] == "NACK":
            assert e["error"] in ErrorCode.__members__ and isinstance(e["detail"], int)
