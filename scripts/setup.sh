#!/usr/bin/env bash
# Idempotent set-up of this checkout on a Debian machine (Python 3.11 as python3).
#
#   1. apt packages: the ARM cross toolchain, newlib, cmocka, clang with its libFuzzer
#      runtime (libclang-rt-14-dev: --no-install-recommends leaves it out of clang), gcc,
#      qemu-user (the int8 exactness tests run onnxruntime under `qemu-x86_64 -cpu Haswell`),
#      qemu-system-arm (the board ELF under QEMU: `pdfs emulate --qemu`, tests/qemu)
#      (installed only when dpkg says they are missing; `apt-get update` only when apt
#      cannot find one of them)
#   2. .venv (created if missing) with `pip install -e '.[plant,train,dev,ray]'` (every extra:
#      the tests need them all; README "Install" says which brings what), re-run only when
#      pyproject.toml changed (stamp: .venv/.pdfs-setup-stamp) or the install is broken
#   3. PlatformIO's core package tool-scons, provisioned offline (scripts/pio_offline.py)
#
# A second run changes nothing and takes a few seconds. Environment:
#   PYTHON=python3.11       interpreter for a new .venv (default python3)
#   PLATFORMIO_CORE_DIR=... PlatformIO state (default ~/.platformio)
#   PDFS_SETUP_QUIET=1      print only what changes
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=$ROOT/.venv
STAMP=$VENV/.pdfs-setup-stamp
PY=${PYTHON:-python3}

say() { echo "setup: $*"; }
info() { [ "${PDFS_SETUP_QUIET:-0}" = 1 ] || say "$@"; }
die() { echo "setup: error: $*" >&2; exit 1; }

# --- 1. apt packages ---------------------------------------------------------------
APT_PACKAGES=(gcc libc6-dev gcc-arm-none-eabi libnewlib-arm-none-eabi libcmocka-dev clang libclang-rt-14-dev qemu-user qemu-system-arm)

missing=()
for pkg in "${APT_PACKAGES[@]}"; do
  if [ "$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)" != "install ok installed" ]; then
    missing+=("$pkg")
  fi
done

if [ ${#missing[@]} -gt 0 ]; then
  command -v apt-get >/dev/null || die "missing ${missing[*]} and there is no apt-get: install them by hand"
  SUDO=()
  if [ "$(id -u)" != 0 ]; then
    command -v sudo >/dev/null || die "missing ${missing[*]}: run as root or install them: apt-get install ${missing[*]}"
    SUDO=(sudo)
  fi
  # Update the package lists only if apt does not know one of the packages.
  need_update=0
  for pkg in "${missing[@]}"; do
    cand=$(apt-cache policy "$pkg" 2>/dev/null | awk '/Candidate:/ {print $2}')
    if [ -z "$cand" ] || [ "$cand" = "(none)" ]; then need_update=1; fi
  done
  if [ $need_update = 1 ]; then
    say "apt-get update"
    "${SUDO[@]}" apt-get update -q
  fi
  say "apt-get install ${missing[*]}"
  "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  info "apt packages present (${APT_PACKAGES[*]})"
fi

# --- 2. virtual environment + editable install ---------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
  command -v "$PY" >/dev/null || die "$PY not found (set PYTHON=/path/to/python3.11)"
  "$PY" -c 'import sys; sys.exit(0 if sys.version_info[:2] >= (3, 11) else 1)' \
    || die "$PY is $("$PY" --version 2>&1); pdfs needs Python >= 3.11 (set PYTHON=...)"
  say "creating .venv with $("$PY" --version 2>&1)"
  "$PY" -m venv "$VENV"
fi

want=$(cat pyproject.toml | sha256sum | cut -d' ' -f1)
have=$(cat "$STAMP" 2>/dev/null || true)
installed_ok() {
  # the editable install points at this checkout and the console script exists
  [ -x "$VENV/bin/pdfs" ] && [ -x "$VENV/bin/pio" ] && "$VENV/bin/python" - "$ROOT" <<'PY' 2>/dev/null
import os, sys
import pdfs_core, pdfs_host, pdfs_plant, pdfs_train
root = os.path.realpath(sys.argv[1])
ok = all(os.path.realpath(m.__file__).startswith(root + os.sep) for m in (pdfs_core, pdfs_plant, pdfs_host, pdfs_train))
sys.exit(0 if ok else 1)
PY
}
if [ "$want" != "$have" ] || ! installed_ok; then
  say "pip install -e '.[plant,train,dev,ray]' (pyproject.toml changed or install incomplete)"
  "$VENV/bin/python" -m pip install --progress-bar off -q -e ".[plant,train,dev,ray]"
  installed_ok || die "the editable install of pdfs does not import from $ROOT"
  echo "$want" > "$STAMP"
else
  info ".venv up to date with pyproject.toml"
fi

# --- 3. PlatformIO offline ------------------------------------------------------------
if [ "${PDFS_SETUP_QUIET:-0}" = 1 ]; then
  "$VENV/bin/python" scripts/pio_offline.py --check -q || "$VENV/bin/python" scripts/pio_offline.py
else
  "$VENV/bin/python" scripts/pio_offline.py
fi
info "done"
