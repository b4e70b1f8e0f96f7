"""Wire robustness of the byte-fed decoder: split at every byte, truncate at every length,
flip every single bit, garbage before a valid frame."""

import random

import pytest

from pdfs_host.protocol import messages as m
from pdfs_host.protocol.framing import MAX_ENCODED, FrameDecoder, encode_frame

TEL = m.Telemetry(t_us=123456, tel_seq=99, accel=(0, -16384, 7), gyro=(1, 0, -1), bus_mv=7400,
                  current_0p1ma=5000, power_mw=3700, setpoint_cdeg=(100, 0, -100), freq_mhz=3000,
                  amp_cdeg=2000, bias_cdeg=0, action=(0, 0, 0), state=1, flags=1, tel_dropped=0,
                  cycle=3)
PING = m.Ping()


def test_split_at_every_byte():
    wire = TEL.encode(5) + PING.encode(6)
    for cut in range(len(wire) + 1):
        dec = FrameDecoder()
        frames = dec.feed(wire[:cut]) + dec.feed(wire[cut:])
        assert [m.decode_message(f) for f in frames] == [TEL, PING]
        assert (dec.crc_errors, dec.framing_errors) == (0, 0)


def test_truncate_at_every_length_then_resync():
    wire = TEL.encode(5)
    good = PING.encode(6)
    for n in range(1, len(wire) - 1):  # drop the tail (and its delimiter), then a delimiter
        dec = FrameDecoder()
        frames = dec.feed(wire[:n] + b"\x00" + good)
        assert [m.decode_message(f) for f in frames] == [PING]
        assert dec.crc_errors + dec.framing_errors == 1, n


def test_every_single_bit_flip_is_detected():
    wire = TEL.encode(5)
    good = PING.encode(6)
    for i in range(len(wire) - 1):
        for bit in range(8):
            bad = bytearray(wire)
            bad[i] ^= 1 << bit
            dec = FrameDecoder()
            frames = dec.feed(bytes(bad) + b"\x00" + good)
            decoded = [m.decode_message(f) for f in frames]
            # the corrupted frame never comes out; the next one always does
            assert TEL not in decoded and decoded[-1] == PING, (i, bit)
            assert all(d == PING for d in decoded)
            assert dec.crc_errors + dec.framing_errors >= 1


@pytest.mark.parametrize("seed", range(5))
def test_random_garbage_then_valid_frame(seed):
    rng = random.Random(seed)
    garbage = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600)))
    dec = FrameDecoder()
    frames = dec.feed(garbage + b"\x00" + TEL.encode(1))
    assert frames and m.decode_message(frames[-1]) == TEL


def test_overlong_run_is_one_framing_error():
    dec = FrameDecoder()
    frames = dec.feed(b"\x05" * (3 * MAX_ENCODED) + b"\x00" + PING.encode(0))
    assert dec.framing_errors == 1 and len(frames) == 1


def test_max_payload_round_trip_and_limit():
    payload = bytes(range(240))
    dec = FrameDecoder()
    (f,) = dec.feed(encode_frame(0x3E, 9, payload))
    assert f.payload == payload
    with pytest.raises(ValueError):
        encode_frame(0x3E, 9, bytes(241))


def test_encoding_rejects_out_of_range_fields():
    with pytest.raises(ValueError, match="SetGait"):
        m.SetGait(freq_mhz=70000, amp_cdeg=0, bias_cdeg=0).encode_payload()
    with pytest.raises(ValueError, match="1..200"):
        m.PolicyChunk(offset=0, data=bytes(201)).encode_payload()


def test_unknown_type_and_version_errors_carry_nack_codes():
    dec = FrameDecoder()
    (f,) = dec.feed(encode_frame(0x30, 1, b""))
    with pytest.raises(m.MessageError) as e:
        m.decode_message(f)
    assert e.value.code.name == "E_UNKNOWN_TYPE"
    (f,) = dec.feed(encode_frame(0x02, 1, b"", ver=7))
    with pytest.raises(m.MessageError) as e:
        m.decode_message(f)
    assert e.value.code.name == "E_PROTO_VERSION" and e.value.detail == 7
