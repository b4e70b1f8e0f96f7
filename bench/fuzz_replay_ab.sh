#!/usr/bin/env bash
# fuzz_commands at REV against the working tree's, on one fixed workload: the same corpus
# replayed by both builds, alternating, so that only the code differs (not the inputs the
# fuzzer happens to make, which bench/fuzz_speed.sh's runs from seeds do).
#
#   bench/fuzz_replay_ab.sh [REV] [REPEATS] [GROW_SECONDS] [PASSES]   (default HEAD~1 5 30 20)
#
# The corpus: the working tree's build fuzzing GROW_SECONDS from scripts/fuzz_seeds.py's seeds
# (-seed=1). Each replay runs every corpus file PASSES times (`fuzz_commands -runs=PASSES
# FILES...`). Prints user+system CPU seconds per replay, the medians, the inputs per CPU
# second of each and the ratio; before it, that both builds reach the same commands, states
# and outcomes on the corpus (their reach summaries, PDFS_FUZZ_CHECK_BOOT=1, must be equal
# line for line, or the comparison stops: the harness's checks changed, not its speed).
set -euo pipefail
cd "$(dirname "$0")/.."
REV="${1:-HEAD~1}"
REPEATS="${2:-5}"
GROW="${3:-30}"
PASSES="${4:-20}"
WORK="${FUZZ_BENCH_DIR:-/tmp/pdfs-fuzz-replay}"
PY="${PYTHON:-.venv/bin/python}"
[ -x "$PY" ] || PY=python3
command -v /usr/bin/time >/dev/null || { echo "fuzz_replay_ab: /usr/bin/time not found (apt-get install time)" >&2; exit 2; }
rm -rf "$WORK" && mkdir -p "$WORK"
git worktree add -q --detach "$WORK/rev" "$REV"
trap 'git worktree remove --force "$WORK/rev"' EXIT
(cd "$WORK/rev" && FUZZ_DIR="$WORK/old" PYTHON="$PY" bash scripts/fuzz_firmware.sh --build)
FUZZ_DIR="$WORK/new" bash scripts/fuzz_firmware.sh --build
"$PY" scripts/fuzz_seeds.py "$WORK/seeds" >/dev/null
mkdir -p "$WORK/corpus"
cp "$WORK/seeds/fuzz_commands/"* "$WORK/corpus/"
(cd "$WORK" && new/bin/fuzz_commands -seed=1 -max_total_time="$GROW" -max_len=1024 -timeout=20 corpus \
    >"$WORK/grow.log" 2>&1)
files=("$WORK"/corpus/*)
echo "corpus: ${#files[@]} files; each replay runs them $PASSES times ($(( ${#files[@]} * PASSES )) inputs)"
for b in old new; do
    PDFS_FUZZ_CHECK_BOOT=1 "$WORK/$b/bin/fuzz_commands" -runs=0 "$WORK/corpus" 2>&1 \
        | sed -n '/fuzz_commands reach/,$p' >"$WORK/$b.reach"
done
if ! diff "$WORK/old.reach" "$WORK/new.reach"; then
    echo "fuzz_replay_ab: the two builds reach different things on the same corpus (diff above)" >&2
    exit 1
fi
echo "reach: equal ($(grep -c . "$WORK/new.reach") lines)"
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) CPUs; before: $(uptime)"
for r in $(seq "$REPEATS"); do
    for b in old new; do
        /usr/bin/time -f "%U %S" -o "$WORK/t" "$WORK/$b/bin/fuzz_commands" -runs="$PASSES" "${files[@]}" \
            >/dev/null 2>&1
        echo "$b $r $(awk '{print $1 + $2}' "$WORK/t")" | tee -a "$WORK/times"
    done
done
echo "after: $(uptime)"
n=$(( ${#files[@]} * PASSES ))
"$PY" - "$WORK/times" "$n" "$REV" <<'PYEOF'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
n, rev = int(sys.argv[2]), sys.argv[3]
med = {b: statistics.median(float(t) for w, _, t in rows if w == b) for b in ("old", "new")}
for b, name in (("old", rev), ("new", "working tree")):
    print(f"median {b} ({name}): {med[b]:.2f} CPU s, {n / med[b]:.0f} inputs per CPU second")
print(f"ratio old/new CPU seconds: {med['old'] / med['new']:.2f}x")
PYEOF
