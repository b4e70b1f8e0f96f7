#!/usr/bin/env bash
# onnxruntime's int8 answer on arm64, checked from an x86-64 machine: the aarch64 wheels of
# numpy and onnxruntime run under Debian's qemu-user (`qemu-aarch64`) with two CPU models,
# cortex-a53 (no dot product: MLAS's SMULL + SMLAL int16-pair kernel) and max (SDOT/UDOT and
# i8mm), against the int8 reference of the same blob (pdfs_core.artifacts.ort_check).
#
#   scripts/check_int8_arm64.sh [INT8_ONNX BLOB] [-n N]     (default: the shipped model, 2000 inputs)
#
# Set-up it does once, into $A64_ROOT (default ~/.cache/pdfs/arm64-root), without touching the
# machine's dpkg configuration: apt with its own state, cache and architecture (arm64) under
# $A64_ROOT/apt downloads Debian's arm64 python3.11 and its libraries, which are unpacked into
# the sysroot; pip puts the aarch64 wheels of numpy and onnxruntime (the versions this venv
# has) into $A64_ROOT/site. qemu-user 7.2 passes the host's /proc/cpuinfo through, and
# onnxruntime's cpuinfo probe crashes on an x86 one: the script puts an arm64 /proc/cpuinfo
# matching each CPU model into the sysroot (qemu's -L prefix is looked up first).
# Exit status: 0 when both models give 0 mismatches, 1 on a mismatch, 2 when the set-up
# cannot be done (no qemu-aarch64, no network to Debian's or PyPI's packages).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=${A64_ROOT:-$HOME/.cache/pdfs/arm64-root}
SITE=$ROOT/site
MODEL=${1:-models/policy_int8.onnx}
BLOB=${2:-models/policy.bin}
N=2000
[ "${3:-}" = "-n" ] && N=${4:-2000}
PIP=${PIP:-.venv/bin/pip}
DEBS=(python3.11-minimal libpython3.11-minimal libpython3.11-stdlib libc6 libgcc-s1 libstdc++6 zlib1g
      libexpat1 libffi8 libbz2-1.0 liblzma5 libssl3 libuuid1 libsqlite3-0 libncursesw6 libtinfo6
      libreadline8 libcrypt1 libdb5.3 libnsl2 libtirpc3)

command -v qemu-aarch64 >/dev/null || { echo "check_int8_arm64: qemu-aarch64 missing (apt-get install qemu-user)" >&2; exit 2; }
if [ ! -x "$ROOT/usr/bin/python3.11" ]; then
    apt_dir=$ROOT/apt
    mkdir -p "$apt_dir/state/lists/partial" "$apt_dir/cache/archives/partial" "$apt_dir/prefs" "$apt_dir/debs"
    touch "$apt_dir/state/status"
    APT=(apt-get -q -o "Dir::State=$apt_dir/state" -o "Dir::State::status=$apt_dir/state/status"
         -o "Dir::Cache=$apt_dir/cache" -o "Dir::Etc::preferencesparts=$apt_dir/prefs"
         -o APT::Architecture=arm64 -o "APT::Architectures::=arm64" -o Debug::NoLocking=1)
    "${APT[@]}" update >/dev/null || { echo "check_int8_arm64: apt-get update (arm64) failed" >&2; exit 2; }
    chmod 777 "$apt_dir/debs"   # apt downloads as user _apt
    (cd "$apt_dir/debs" && "${APT[@]}" download "${DEBS[@]}" >/dev/null) \
        || { echo "check_int8_arm64: downloading the arm64 packages failed" >&2; exit 2; }
    for d in "$apt_dir"/debs/*.deb; do dpkg-deb -x "$d" "$ROOT"; done
fi
if [ ! -d "$SITE/onnxruntime" ]; then
    ver() { .venv/bin/python -c "import importlib.metadata as m; print(m.version('$1'))"; }
    "$PIP" install -q --target "$SITE" --only-binary=:all: --python-version 3.11 --implementation cp \
        --platform manylinux_2_28_aarch64 --platform manylinux2014_aarch64 --platform manylinux_2_17_aarch64 \
        "numpy==$(ver numpy)" "onnxruntime==$(ver onnxruntime)" 2>&1 | grep -v "^WARNING: Location" || true
    [ -d "$SITE/onnxruntime" ] || { echo "check_int8_arm64: installing the aarch64 wheels failed" >&2; exit 2; }
fi
mkdir -p "$ROOT/proc" "$ROOT/sys/devices/system/cpu"
echo 0 > "$ROOT/sys/devices/system/cpu/possible"
echo 0 > "$ROOT/sys/devices/system/cpu/present"
status=0
for cpu in cortex-a53 max; do
    if [ "$cpu" = cortex-a53 ]; then
        feats="fp asimd evtstrm aes pmull sha1 sha2 crc32 cpuid"; part=0xd03
    else
        feats="fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid asimdrdm jscvt fcma lrcpc dcpop sha3 asimddp sha512 sve asimdfhm i8mm bf16"; part=0xd49
    fi
    printf 'processor\t: 0\nBogoMIPS\t: 50.00\nFeatures\t: %s\nCPU implementer\t: 0x41\nCPU architecture: 8\nCPU variant\t: 0x0\nCPU part\t: %s\nCPU revision\t: 4\n\n' \
        "$feats" "$part" > "$ROOT/proc/cpuinfo"
    echo "== qemu-aarch64 -cpu $cpu"
    if ! PYTHONPATH="$SITE:$PWD/core" qemu-aarch64 -L "$ROOT" -cpu "$cpu" "$ROOT/usr/bin/python3.11" \
            -m pdfs_core.artifacts.ort_check "$MODEL" "$BLOB" -n "$N"; then
        status=1
    fi
done
exit $status
