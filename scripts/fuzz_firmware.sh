#!/usr/bin/env bash
# Fuzz the firmware's frame parser and command handler with libFuzzer (clang), for a
# bounded time, and report how many inputs ran and what was found.
#
#   scripts/fuzz_firmware.sh [SECONDS_PER_TARGET]     (default 60)
#
# Targets (firmware/fuzz/): fuzz_frame (frame decoder + COBS), fuzz_commands (the whole
# firmware on the simulation HAL, fed framed commands and raw line bytes). Built with
# -fsanitize=fuzzer,address,undefined. Seeds: every frame of spec/vectors/protocol_v2.json.
# Work files in ${FUZZ_DIR:-/tmp/pdfs-fuzz}: corpus/<target>/ (grows between runs),
# crash-*/leak-*/timeout-* files for findings. Exit status: 0 no findings, 1 findings,
# 2 build or set-up error.
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_PER_TARGET="${1:-60}"
FUZZ_DIR="${FUZZ_DIR:-/tmp/pdfs-fuzz}"
CLANG="${CLANG:-clang}"
PY="${PYTHON:-.venv/bin/python}"
[ -x "$PY" ] || PY=python3
command -v "$CLANG" >/dev/null || { echo "fuzz_firmware: clang not found (apt-get install clang)" >&2; exit 2; }
mkdir -p "$FUZZ_DIR/bin" "$FUZZ_DIR/corpus/fuzz_frame" "$FUZZ_DIR/corpus/fuzz_commands" "$FUZZ_DIR/findings"

CFLAGS=(-std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
        -DPDFS_TARGET_HOST=1 -Ifirmware/include -Ifirmware/src)
CORE=(firmware/src/core/*.c)
SIM=(firmware/src/hal/sim/*.c firmware/src/app/*.c)
"$CLANG" "${CFLAGS[@]}" firmware/fuzz/fuzz_frame.c firmware/src/core/cobs.c firmware/src/core/frame.c \
    firmware/src/core/crc.c -o "$FUZZ_DIR/bin/fuzz_frame" || exit 2
"$CLANG" "${CFLAGS[@]}" firmware/fuzz/fuzz_commands.c "${CORE[@]}" "${SIM[@]}" -lm \
    -o "$FUZZ_DIR/bin/fuzz_commands" || exit 2

# seeds from the shared vectors: wire bytes for fuzz_frame, framed records for fuzz_commands
"$PY" - "$FUZZ_DIR" <<'PYEOF' || exit 2
import json, sys, pathlib
out = pathlib.Path(sys.argv[1]) / "corpus"
vec = json.loads(pathlib.Path("spec/vectors/protocol_v2.json").read_text())
for i, f in enumerate(vec["frames"]):
    (out / "fuzz_frame" / f"seed_frame_{i:02d}").write_bytes(bytes.fromhex(f["wire_hex"]))
    if f["type"] < 0x80:
        payload = bytes.fromhex(f["payload_hex"])
        rec = bytes([0, f["type"], f["seq"], len(payload)]) + payload
        (out / "fuzz_commands" / f"seed_cmd_{i:02d}").write_bytes(rec)
for i, b in enumerate(vec["bad_frames"]):
    raw = bytes.fromhex(b["wire_hex"])
    (out / "fuzz_frame" / f"seed_bad_{i:02d}").write_bytes(raw)
    (out / "fuzz_commands" / f"seed_raw_{i:02d}").write_bytes(bytes([1, min(len(raw), 255)]) + raw[:255])
# a trial: open-loop start, fixes, stop; and a policy upload begin / chunk / commit
start = bytes([0, 0x05, 1, 20, 0, 0]) + (1000).to_bytes(4, "little", signed=True) + bytes(4) \
    + (5000).to_bytes(4, "little") + (3000).to_bytes(2, "little") + (2000).to_bytes(2, "little") + bytes(2)
fix = bytes([20, 0x07, 2, 12]) + bytes(12)
(out / "fuzz_commands" / "seed_trial").write_bytes(start + fix * 4 + bytes([0, 0x06, 3, 1, 0]))
blob = pathlib.Path("models/policy.bin")
if blob.exists():
    data = blob.read_bytes()
    import zlib
    rec = bytes([0, 0x0A, 5, 8]) + len(data).to_bytes(4, "little") + zlib.crc32(data).to_bytes(4, "little")
    for off in range(0, len(data), 200):
        chunk = data[off:off + 200]
        rec += bytes([0, 0x0B, 6, 4 + len(chunk)]) + off.to_bytes(4, "little") + chunk
    rec += bytes([0, 0x0C, 7, 0])
    (out / "fuzz_commands" / "seed_policy_upload").write_bytes(rec)
PYEOF

status=0
for target in fuzz_frame fuzz_commands; do
    log="$FUZZ_DIR/$target.log"
    max_len=512; [ "$target" = fuzz_commands ] && max_len=8192
    echo "== $target: ${SECONDS_PER_TARGET} s" >&2
    set +e
    (cd "$FUZZ_DIR/findings" && "$FUZZ_DIR/bin/$target" -max_total_time="$SECONDS_PER_TARGET" \
        -max_len="$max_len" -timeout=20 -rss_limit_mb=1024 -print_final_stats=1 \
        "$FUZZ_DIR/corpus/$target") >"$log" 2>&1
    rc=$?
    set -e
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo "?")
    corpus=$(ls "$FUZZ_DIR/corpus/$target" | wc -l)
    found=$(grep -c 'ERROR: \|SUMMARY: \|deadly signal' "$log" || true)
    echo "$target: $runs inputs run, coverage $cov edges, corpus $corpus files, findings: $found (exit $rc, log $log)"
    if [ "$rc" -ne 0 ] || [ "$found" -ne 0 ]; then
        status=1
        grep -m5 'ERROR: \|SUMMARY: \|Test unit written' "$log" || true
    fi
done
exit $status
