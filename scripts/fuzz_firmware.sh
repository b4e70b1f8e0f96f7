#!/usr/bin/env bash
# Fuzz the firmware's frame parser and command handler with libFuzzer (clang), for a
# bounded time or number of inputs, and report how many inputs ran and what was found.
#
#   scripts/fuzz_firmware.sh [SECONDS_PER_TARGET]     (default 60)
#   scripts/fuzz_firmware.sh --build                  (build the targets only)
#   FUZZ_RUNS=10000000 scripts/fuzz_firmware.sh       (that many inputs per target instead)
#   FUZZ_TARGETS=fuzz_commands scripts/fuzz_firmware.sh 30     (one target)
#
# Targets (firmware/fuzz/): fuzz_frame (frame decoder + COBS), fuzz_commands (the whole
# firmware on the fuzz HAL, booted once and restored per input, fed records: framed commands,
# whole policy uploads, raw line bytes, time, sensor faults, resets; docs/firmware.md,
# Fuzzing). Seeds: scripts/fuzz_seeds.py (every frame and bad frame of
# spec/vectors/protocol_v2.json, trials, uploads). Work files in ${FUZZ_DIR:-/tmp/pdfs-fuzz}:
# corpus/<target>/ (grows between runs), <target>.log (fuzz_commands's ends with how many
# inputs reached each command, trial state and upload outcome), crash-*/leak-*/timeout-* files
# in findings/. Exit status: 0 no findings, 1 findings, 2 build or set-up error.
#
# Throughput against the harness before the fuzz HAL: bench/fuzz_speed.sh [SECONDS] [REPEATS].
# One input again, with every device frame printed: PDFS_FUZZ_TRACE=1 fuzz_commands FILE.
# The snapshot check (each input also from a real power-on, compared byte for byte):
# PDFS_FUZZ_CHECK_BOOT=1 fuzz_commands -runs=N CORPUS.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_ONLY=0
[ "${1:-}" = --build ] && { BUILD_ONLY=1; shift; }
SECONDS_PER_TARGET="${1:-60}"
FUZZ_RUNS="${FUZZ_RUNS:-}"
FUZZ_TARGETS="${FUZZ_TARGETS:-fuzz_frame fuzz_commands}"
FUZZ_DIR="${FUZZ_DIR:-/tmp/pdfs-fuzz}"
CLANG="${CLANG:-clang}"
PY="${PYTHON:-.venv/bin/python}"
[ -x "$PY" ] || PY=python3
command -v "$CLANG" >/dev/null || { echo "fuzz_firmware: clang not found (apt-get install clang)" >&2; exit 2; }
mkdir -p "$FUZZ_DIR/bin" "$FUZZ_DIR/corpus/fuzz_frame" "$FUZZ_DIR/corpus/fuzz_commands" "$FUZZ_DIR/findings"

# fuzz_frame: the decoder, COBS and CRC with full instrumentation (coverage, comparison
# tracing, ASan, UBSan). fuzz_commands (docs/firmware.md, Fuzzing): the firmware units that
# decode and judge host input get comparison tracing too; the rest of the firmware edge
# coverage; all of it ASan and UBSan. Not instrumented for coverage: the fuzz HAL and the sim
# HAL's device models (ASan and UBSan, no coverage), crc.c, cobs.c and frame.c (plain: they
# are fuzz_frame's target) and the harness itself (plain: the host side of the checks).
SAN=(-fsanitize=address,undefined -fno-sanitize-recover=all)
COMMON=(-std=c11 -g -O2 -DPDFS_TARGET_HOST=1 -Ifirmware/include -Ifirmware/src)
"$CLANG" "${COMMON[@]}" "${SAN[@]}" -fsanitize=fuzzer firmware/fuzz/fuzz_frame.c \
    firmware/src/core/cobs.c firmware/src/core/frame.c firmware/src/core/crc.c \
    -o "$FUZZ_DIR/bin/fuzz_frame" || exit 2
OBJ="$FUZZ_DIR/obj"
rm -rf "$OBJ" && mkdir -p "$OBJ"
compile() { # object name, then flags and the source
    local name=$1; shift
    "$CLANG" "${COMMON[@]}" "$@" -c -o "$OBJ/$name.o"
}
for src in firmware/src/core/*.c firmware/src/app/*.c; do
    unit=$(basename "$src" .c)
    case $unit in
        crc | cobs | frame) compile "$unit" "$src" ;;
        commands | ctl_commands | params | policy_store | proto_msg)
            compile "$unit" "${SAN[@]}" -fsanitize=fuzzer-no-link "$src" ;;
        *) compile "$unit" "${SAN[@]}" -fsanitize-coverage=inline-8bit-counters,pc-table "$src" ;;
    esac || exit 2
done
for src in firmware/fuzz/fuzz_hal.c firmware/src/hal/sim/sim_i2c.c firmware/src/hal/sim/emul_*.c; do
    compile "hal_$(basename "$src" .c)" "${SAN[@]}" "$src" || exit 2
done
compile harness_fuzz_commands firmware/fuzz/fuzz_commands.c || exit 2
"$CLANG" -fsanitize=fuzzer,address,undefined "$OBJ"/*.o -lm -o "$FUZZ_DIR/bin/fuzz_commands" || exit 2
[ "$BUILD_ONLY" = 1 ] && exit 0

"$PY" scripts/fuzz_seeds.py "$FUZZ_DIR/corpus" || exit 2

status=0
for target in $FUZZ_TARGETS; do
    log="$FUZZ_DIR/$target.log"
    max_len=512; [ "$target" = fuzz_commands ] && max_len=1024
    if [ -n "$FUZZ_RUNS" ]; then bound=(-runs="$FUZZ_RUNS"); else bound=(-max_total_time="$SECONDS_PER_TARGET"); fi
    echo "== $target: ${bound[*]}" >&2
    set +e
    (cd "$FUZZ_DIR/findings" && "$FUZZ_DIR/bin/$target" "${bound[@]}" \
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
