#!/usr/bin/env bash
# Inputs per second of the command-handler fuzz target: the harness of REV (before the fuzz
# HAL: the sim HAL booted per input, virtual time at the baud rate) against the current one,
# in the same run, alternating, each from its own seeds in a fresh corpus for SECONDS.
#
#   bench/fuzz_speed.sh [SECONDS] [REPEATS] [REV]      (default 60 3 ed6d445)
#
# Prints, per run, the inputs, the wall-clock and CPU seconds, inputs per wall second and per
# CPU second (this machine is shared: the CPU figure is the one that load does not halve),
# then the medians and the ratio new / old of each, and `uptime` before and after.
# The old harness is REV's firmware/fuzz/fuzz_commands.c with one line changed: it checked
# `f.ver != 1u` and protocol v2 made every device frame fail that (it aborted on the first
# frame); it is built as REV's fuzz_firmware.sh built it, against today's firmware.
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH="${1:-60}"
REPEATS="${2:-3}"
REV="${3:-ed6d445}"
WORK="${FUZZ_BENCH_DIR:-/tmp/pdfs-fuzz-bench}"
CLANG="${CLANG:-clang}"
PY="${PYTHON:-.venv/bin/python}"
[ -x "$PY" ] || PY=python3
command -v /usr/bin/time >/dev/null || { echo "fuzz_speed: /usr/bin/time not found (apt-get install time)" >&2; exit 2; }
rm -rf "$WORK" && mkdir -p "$WORK/old" "$WORK/new"

# the current harness, built by the script; its seeds
FUZZ_DIR="$WORK/new" bash scripts/fuzz_firmware.sh --build
"$PY" scripts/fuzz_seeds.py "$WORK/new/seeds"

# REV's harness (the protocol version fixed) and REV's seeds (the python in its script)
git show "$REV:firmware/fuzz/fuzz_commands.c" | sed 's/f\.ver != 1u/f.ver != PDFS_PROTO_VERSION/' \
    >"$WORK/old/fuzz_commands.c"
grep -q 'f.ver != PDFS_PROTO_VERSION' "$WORK/old/fuzz_commands.c" \
    || { echo "fuzz_speed: $REV's harness has no version check to fix; is REV right?" >&2; exit 2; }
"$CLANG" -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
    -DPDFS_TARGET_HOST=1 -Ifirmware/include -Ifirmware/src "$WORK/old/fuzz_commands.c" \
    firmware/src/core/*.c firmware/src/hal/sim/*.c firmware/src/app/*.c -lm \
    -o "$WORK/old/fuzz_commands"
mkdir -p "$WORK/old/seeds/corpus/fuzz_frame" "$WORK/old/seeds/corpus/fuzz_commands"
git show "$REV:scripts/fuzz_firmware.sh" | sed -n "/^\"\$PY\" - \"\$FUZZ_DIR\" <<'PYEOF'/,/^PYEOF/p" \
    | sed '1d;$d' >"$WORK/old/seeds.py"
"$PY" "$WORK/old/seeds.py" "$WORK/old/seeds"
mv "$WORK/old/seeds/corpus/fuzz_commands" "$WORK/old/seedset"
mv "$WORK/new/seeds/fuzz_commands" "$WORK/new/seedset"

echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) CPUs; before: $(uptime)"
printf '%-4s %3s %10s %7s %7s %9s %9s\n' which rep inputs wall_s cpu_s per_wall per_cpu
for rep in $(seq 1 "$REPEATS"); do
    for which in old new; do
        corpus="$WORK/$which/corpus_$rep"
        rm -rf "$corpus" && cp -r "$WORK/$which/seedset" "$corpus"
        log="$WORK/$which/run_$rep.log"
        bin="$WORK/old/fuzz_commands"; [ "$which" = new ] && bin="$WORK/new/bin/fuzz_commands"
        /usr/bin/time -f 'TIME %e %U %S' "$bin" -max_total_time="$SECONDS_EACH" \
            -max_len=8192 -timeout=20 -rss_limit_mb=1024 -print_final_stats=1 "$corpus" >"$log" 2>&1 \
            || { echo "fuzz_speed: $which run $rep failed, see $log" >&2; exit 1; }
        runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
        read -r wall user sys < <(sed -n 's/^TIME //p' "$log")
        cpu=$(echo "$user + $sys" | bc -l)
        printf '%-4s %3d %10d %7.1f %7.1f %9.0f %9.0f\n' "$which" "$rep" "$runs" "$wall" "$cpu" \
            "$(echo "$runs / $wall" | bc -l)" "$(echo "$runs / $cpu" | bc -l)"
    done
done | tee "$WORK/table.txt"
echo "after: $(uptime)"
"$PY" - "$WORK/table.txt" <<'PYEOF'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1]) if l.split() and l.split()[0] in ("old", "new")]
med = {w: [statistics.median(float(r[i]) for r in rows if r[0] == w) for i in (5, 6)] for w in ("old", "new")}
for w in ("old", "new"):
    print(f"median {w}: {med[w][0]:.0f} inputs/s wall, {med[w][1]:.0f} inputs per CPU second")
print(f"ratio new/old: {med['new'][0] / med['old'][0]:.1f}x wall, {med['new'][1] / med['old'][1]:.1f}x per CPU second")
PYEOF
