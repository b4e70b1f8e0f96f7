"""Seed corpora for the firmware fuzz targets (scripts/fuzz_firmware.sh).

    python scripts/fuzz_seeds.py CORPUS_DIR

fuzz_frame/: the wire bytes of every frame and bad frame of spec/vectors/protocol_v2.json.
fuzz_commands/: records in the format firmware/fuzz/fuzz_commands.c reads: every host
command of the vectors, the bad frames as raw line bytes, and scenarios that reach the trial
states (open-loop, host and onboard trials to their horizon, STOP, a host timeout, a sensor
fault), the policy upload (whole, corrupted, wrong CRC, flash failures, a resumed chunk), a
REBOOT and a stalled main loop.
"""

import json
import pathlib
import struct
import sys

# record ops and the time code (k >> 4) of fuzz_commands.c
CMD, RAW, BURST, UPLOAD, TIME, SENSOR, RESET, STALL = range(8)
DT_1MS, DT_10MS, DT_100MS = 8, 11, 14

START_TRIAL, STOP, POS_FIX, SET_ACTION, SET_GAIT, REBOOT, HELLO = 0x05, 0x06, 0x07, 0x04, 0x03, 0x0E, 0x01


def cmd(type_, seq, payload=b"", dt=DT_1MS):
    return bytes([CMD | dt << 4, type_, seq & 0xFF, len(payload)]) + payload


def time_ms(ms):
    """TIME records (each runs at most 1023 ms)"""
    out = b""
    while ms > 0:
        step = min(ms, 1000)
        out += bytes([TIME]) + struct.pack("<H", step)
        ms -= step
    return out


def start_trial(seq, mode, horizon_ms=1000, freq_mhz=2000, amp_cdeg=2000, bias_cdeg=0):
    p = struct.pack("<BBiiIHHh", mode, 0, 1000, 0, horizon_ms, freq_mhz, amp_cdeg, bias_cdeg)
    return cmd(START_TRIAL, seq, p)


def pos_fix(seq, x=0, y=0, age_ms=5):
    return cmd(POS_FIX, seq, struct.pack("<iihH", x, y, 0, age_ms))


def trial(seq, mode, steps=10, step_ms=100, action=False):
    """a trial to its horizon: a fix (and an action) every step_ms, then the ramp down"""
    rec = pos_fix(seq) + start_trial(seq + 1, mode)
    seq += 1
    for k in range(steps):
        seq += 1
        rec += pos_fix(seq, x=100 * k)
        if action:
            seq += 1
            rec += cmd(SET_ACTION, seq, struct.pack("<hhh", 1000 * (k % 3), -2000, 500))
        rec += time_ms(step_ms)
    return rec + time_ms(300) + cmd(HELLO, seq + 1)


def scenarios():
    yield "trial_open_loop", trial(1, 0)
    yield "trial_host", trial(1, 1, action=True)
    yield "trial_onboard", trial(1, 2)
    yield "trial_stop", start_trial(1, 0) + pos_fix(2) + time_ms(300) + cmd(STOP, 3, b"\x00") + time_ms(600)
    yield "trial_host_timeout", start_trial(1, 1, horizon_ms=3000) + time_ms(1100)
    yield "gait_stall", cmd(SET_GAIT, 1, struct.pack("<HHh", 2000, 2000, 0)) + bytes([STALL, 30]) + time_ms(400)
    yield "reset_watchdog", cmd(HELLO, 1) + bytes([RESET, 1]) + cmd(HELLO, 2)
    yield "sensor_fault", bytes([SENSOR, 1 << 1]) + time_ms(50) + start_trial(1, 0) + cmd(HELLO, 2)
    yield "reboot", cmd(REBOOT, 1, dt=DT_10MS) + time_ms(20) + cmd(HELLO, 2)
    yield "burst", bytes([BURST, 7, 200]) + bytes(range(1, 201)) + cmd(HELLO, 1)
    # uploads: flags bit 0-1 chunk size, 2 change a byte (pos bit 7: and make the blob's CRC
    # right again), 3 wrong CRC in POLICY_BEGIN, 4/5 program/erase failure, 6 a chunk skipped
    # and resumed, 7 no COMMIT
    for name, flags, pos in [("upload", 0x00, 7), ("upload_small_chunks", 0x03, 7),
                             ("upload_corrupt", 0x04, 70), ("upload_corrupt_magic", 0x04, 0x80),
                             ("upload_corrupt_version", 0x04, 4), ("upload_corrupt_spec", 0x04, 0x88),
                             ("upload_corrupt_shape", 0x04, 20), ("upload_corrupt_size", 0x04, 49),
                             ("upload_corrupt_payload", 0x04, 0xC7), ("upload_bad_crc", 0x08, 7),
                             ("upload_flash_fail", 0x10, 7), ("upload_erase_fail", 0x20, 7),
                             ("upload_resume", 0x41, 7), ("upload_open", 0x80, 7)]:
        up = bytes([UPLOAD | DT_10MS << 4, flags, 1, pos])
        yield name, up + cmd(HELLO, 200) + start_trial(201, 2) + time_ms(300)
    yield "upload_revert", bytes([UPLOAD, 0, 1, 0]) + cmd(0x0D, 100) + time_ms(30)


def main(out):
    out = pathlib.Path(out)
    (out / "fuzz_frame").mkdir(parents=True, exist_ok=True)
    (out / "fuzz_commands").mkdir(parents=True, exist_ok=True)
    vec = json.loads(pathlib.Path("spec/vectors/protocol_v2.json").read_text())
    for i, f in enumerate(vec["frames"]):
        (out / "fuzz_frame" / f"seed_frame_{i:02d}").write_bytes(bytes.fromhex(f["wire_hex"]))
        if f["type"] < 0x80:
            payload = bytes.fromhex(f["payload_hex"])
            (out / "fuzz_commands" / f"seed_cmd_{i:02d}").write_bytes(cmd(f["type"], f["seq"], payload))
    for i, b in enumerate(vec["bad_frames"]):
        raw = bytes.fromhex(b["wire_hex"])
        (out / "fuzz_frame" / f"seed_bad_{i:02d}").write_bytes(raw)
        (out / "fuzz_commands" / f"seed_raw_{i:02d}").write_bytes(bytes([RAW, min(len(raw), 255)]) + raw[:255])
    for name, rec in scenarios():
        (out / "fuzz_commands" / f"seed_{name}").write_bytes(rec)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: fuzz_seeds.py CORPUS_DIR")
    main(sys.argv[1])
