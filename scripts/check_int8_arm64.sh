#!/usr/bin/env bash
# onnxruntime's int8 answer on arm64, checked from an x86-64 machine: the aarch64 wheels of
# numpy and onnxruntime run under Debian's qemu-user (`qemu-aarch64`) with two CPU models,
# cortex-a53 (no dot product: MLAS's SMULL + SMLAL int16-pair kernel) and max (SDOT/UDOT and
# i8mm), against the int8 reference of the same blob (pdfs_host.artifacts.ort_check).
#
#   scripts/check_int8_arm64.sh [INT8_ONNX BLOB] [-n N]     (default: the shipped model, 2000 inputs)
#
# Set-up it does once (root): `dpkg --add-architecture arm64` and `apt-get update` (so that
# apt can download arm64 packages: this changes the machine's dpkg configuration, which is why
# the test suite does not run it), then Debian's arm64 python3.11 and its libraries unpacked
# into $A64_ROOT (default ~/.cache/pdfs/arm64-root) and the aarch64 wheels into its site dir.
# qemu-user 7.2 passes the host's /proc/cpuinfo through, and onnxruntime's cpuinfo probe
# crashes on an x86 one: the script puts an arm64 /proc/cpuinfo matching each CPU model into
# the sysroot (qemu's -L prefix is looked up first). Exit status 0 when both models give 0
# mismatches.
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
    if ! dpkg --print-foreign-architectures | grep -qx arm64; then
        echo "check_int8_arm64: dpkg --add-architecture arm64 && apt-get update" >&2
        dpkg --add-architecture arm64
        apt-get update -q >/dev/null
    fi
    tmp=$(mktemp -d)
    chmod 755 "$tmp"   # apt downloads as user _apt
    (cd "$tmp" && for p in "${DEBS[@]}"; do apt-get download -q "$p:arm64" >/dev/null; done)
    mkdir -p "$ROOT"
    for d in "$tmp"/*.deb; do dpkg-deb -x "$d" "$ROOT"; done
    rm -rf "$tmp"
fi
if [ ! -d "$SITE/onnxruntime" ]; then
    ver() { .venv/bin/python -c "import importlib.metadata as m; print(m.version('$1'))"; }
    "$PIP" install -q --target "$SITE" --only-binary=:all: --python-version 3.11 --implementation cp \
        --platform manylinux_2_28_aarch64 --platform manylinux2014_aarch64 --platform manylinux_2_17_aarch64 \
        "numpy==$(ver numpy)" "onnxruntime==$(ver onnxruntime)" 2>&1 | grep -v "^WARNING: Location" || true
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
    if ! PYTHONPATH="$SITE:$PWD/host" qemu-aarch64 -L "$ROOT" -cpu "$cpu" "$ROOT/usr/bin/python3.11" \
            -m pdfs_host.artifacts.ort_check "$MODEL" "$BLOB" -n "$N"; then
        status=1
    fi
done
exit $status
