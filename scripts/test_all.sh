#!/usr/bin/env bash
# The project's test command (README, .ci/run): set-up, then every test.
#
#   1. scripts/setup.sh                    (idempotent; seconds when nothing changed)
#   2. pytest -q                           host + training tests (tests/)
#   3. pio test -e native                  firmware unit tests (cmocka, host gcc)
#   4. pio test -e native_asan             the same under AddressSanitizer + UBSan
#   5. pio run  -e blackpill_f411ce        the board firmware (Cortex-M4F), with RAM/Flash use
#
# Every step runs even if an earlier one failed; the exit status is non-zero if any
# failed (pytest finding no tests counts as a failure). The last lines are a summary:
#   pytest: N passed, N failed
#   firmware: N passed, N failed
# Extra arguments go to pytest (e.g. `bash scripts/test_all.sh -m "not slow"`).
set -uo pipefail
cd "$(dirname "$0")/.."

export PLATFORMIO_SETTING_ENABLE_TELEMETRY=no
export PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL=3650

LOGDIR=$(mktemp -d "${TMPDIR:-/tmp}/pdfs-test-all.XXXXXX")
trap 'rm -rf "$LOGDIR"' EXIT

failures=()
strip_ansi() { sed -e 's/\x1b\[[0-9;]*[A-Za-z]//g'; }
banner() { printf '\n===== %s =====\n' "$*"; }

# -- 1. set-up --------------------------------------------------------------------------
banner "set-up (scripts/setup.sh)"
if ! bash scripts/setup.sh; then
  echo "test_all: set-up failed; nothing was tested" >&2
  exit 1
fi
PIO=.venv/bin/pio
PYTEST=.venv/bin/pytest

# -- 2. pytest --------------------------------------------------------------------------
banner "pytest"
"$PYTEST" -q "$@" 2>&1 | tee "$LOGDIR/pytest.log"
py_rc=${PIPESTATUS[0]}
# last summary line, e.g. "3 failed, 40 passed, 2 skipped in 1.23s"
py_line=$(strip_ansi < "$LOGDIR/pytest.log" | grep -E '^(=+ )?[0-9]+ (passed|failed|error|errors|skipped|deselected|xfailed|xpassed)|no tests ran' | tail -n 1)
count() { echo "$1" | grep -oE "[0-9]+ $2" | head -n 1 | grep -oE '^[0-9]+' || echo 0; }
py_passed=$(count "$py_line" passed)
py_failed=$(( $(count "$py_line" failed) + $(count "$py_line" 'errors?') ))
if [ "$py_rc" -eq 5 ]; then
  echo "test_all: pytest collected no tests: that counts as a failure" >&2
  failures+=("pytest (no tests)")
elif [ "$py_rc" -ne 0 ]; then
  failures+=("pytest (exit $py_rc)")
  [ "$py_failed" -gt 0 ] || py_failed=1
fi

# -- 3/4. firmware unit tests -------------------------------------------------------------
fw_passed=0
fw_failed=0
fw_lines=()
for env in native native_asan; do
  banner "pio test -e $env"
  "$PIO" test -e "$env" 2>&1 | tee "$LOGDIR/$env.log"
  rc=${PIPESTATUS[0]}
  # PlatformIO's last line: "N test cases: [F failed, ][S skipped, ]P succeeded in ..."
  line=$(strip_ansi < "$LOGDIR/$env.log" | grep -E '[0-9]+ test cases: ' | tail -n 1)
  total=$(echo "$line" | grep -oE '[0-9]+ test cases' | grep -oE '^[0-9]+' || echo 0)
  passed=$(count "$line" succeeded)
  skipped=$(count "$line" skipped)
  failed=$(( total - passed - skipped ))   # failed + errored (build errors, crashes)
  if [ -z "$line" ] || [ "$total" -eq 0 ]; then
    echo "test_all: pio test -e $env reported no test cases: that counts as a failure" >&2
    [ "$failed" -gt 0 ] || failed=1
    failures+=("pio test -e $env (no test cases)")
  elif [ "$rc" -ne 0 ]; then
    [ "$failed" -gt 0 ] || failed=1
    failures+=("pio test -e $env (exit $rc)")
  fi
  fw_passed=$(( fw_passed + passed ))
  fw_failed=$(( fw_failed + failed ))
  fw_lines+=("firmware $env: $passed passed, $failed failed")
done

# -- 5. board build -----------------------------------------------------------------------
banner "pio run -e blackpill_f411ce"
"$PIO" run -e blackpill_f411ce 2>&1 | tee "$LOGDIR/board.log"
board_rc=${PIPESTATUS[0]}
board_mem=$(strip_ansi < "$LOGDIR/board.log" | grep -E '^(RAM|Flash):' | sed -E 's/\[[= ]*\] *//; s/ +/ /g' | paste -sd';' -)
if [ "$board_rc" -eq 0 ]; then
  board_line="board blackpill_f411ce: built ($board_mem)"
else
  board_line="board blackpill_f411ce: FAILED (exit $board_rc)"
  failures+=("pio run -e blackpill_f411ce (exit $board_rc)")
fi

# -- summary --------------------------------------------------------------------------------
banner "summary"
for l in "${fw_lines[@]}"; do echo "$l"; done
echo "$board_line"
echo "pytest: $py_passed passed, $py_failed failed"
echo "firmware: $fw_passed passed, $fw_failed failed"
if [ ${#failures[@]} -gt 0 ]; then
  echo "test_all: FAILED: ${failures[*]}"
  exit 1
fi
echo "test_all: all passed"
