#!/usr/bin/env bash
# The main job: set-up, then the end-to-end demo (`pdfs demo`).
#
# Until `pdfs demo` exists this says so, and runs what exists: `pdfs doctor`, the board
# firmware build and the emulator library build. Arguments go to `pdfs demo`.
set -euo pipefail
cd "$(dirname "$0")/.."

export PLATFORMIO_SETTING_ENABLE_TELEMETRY=no
export PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL=3650

bash scripts/setup.sh

if .venv/bin/pdfs demo --help >/dev/null 2>&1; then
  exec .venv/bin/pdfs demo "$@"
fi

cat <<'TXT'

demo: `pdfs demo` does not exist yet, so there is no end-to-end demo to run.
demo: What exists so far, run below:
demo:   pdfs doctor                    what this machine has of the toolchain
demo:   pio run -e blackpill_f411ce    the board firmware (firmware.elf / firmware.bin)
demo:   pio run -e emulator            the firmware as a host library for the HIL emulator
TXT
echo
echo "demo: the pdfs commands there are:"
.venv/bin/pdfs --help | sed -n '/positional arguments:/,/^options:/p' | sed '$d'

echo
echo "demo: \$ pdfs doctor"
.venv/bin/pdfs doctor

echo
echo "demo: \$ pio run -e blackpill_f411ce"
.venv/bin/pio run -e blackpill_f411ce
ls -l .pio/build/blackpill_f411ce/firmware.elf .pio/build/blackpill_f411ce/firmware.bin

echo
echo "demo: \$ pio run -e emulator"
if .venv/bin/pio run -e emulator; then
  ls -l .pio/build/emulator/libpdfs_fw.so
else
  echo "demo: the emulator library does not build yet (see the errors above); the board build did."
fi
echo
echo "demo: done (no end-to-end demo yet: it comes with \`pdfs demo\`)."
