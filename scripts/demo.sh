#!/usr/bin/env bash
# The main job: set-up, then the end-to-end demo (`pdfs demo`). Arguments go to `pdfs demo`.
set -euo pipefail
cd "$(dirname "$0")/.."

export PLATFORMIO_SETTING_ENABLE_TELEMETRY=no
export PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL=3650

bash scripts/setup.sh

exec .venv/bin/pdfs demo "$@"
