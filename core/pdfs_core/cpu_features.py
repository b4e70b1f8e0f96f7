"""The CPU's int8 dot-product features, as onnxruntime's MLAS would see them.

MLAS picks its int8 kernel by CPUID (x86-64) or HWCAP (arm64) at start-up; whether it adds
products in a saturating int16 (AVX2, AVX-512BW without VNNI; arm64 without dot product) or
straight into int32 (VNNI, AVX-VNNI, AMX, arm64 SDOT/i8mm) is what made the int8 answers
depend on the machine (pdfs_core.artifacts.int8_bounds). `pdfs doctor` and the exactness
tests report these features.

On x86-64 the features come from the CPUID instruction itself (a 30-byte routine run through
ctypes), so that under `qemu-x86_64 -cpu Haswell` they are the emulated CPU's, not the host's
(qemu-user passes the host's /proc/cpuinfo through). The OS must also enable the register
state (XCR0: AVX, AVX-512, AMX tiles); a feature counts only when both say so, as in MLAS.
Elsewhere they come from NumPy's own CPU detection (`numpy._core._multiarray_umath.
__cpu_features__`) and /proc/cpuinfo.
"""

from __future__ import annotations

import ctypes
import mmap
import platform
from functools import lru_cache

# cpuid(leaf, subleaf, out[4]) -> eax, ebx, ecx, edx (System V: edi, esi, rdx)
_CPUID_CODE = bytes.fromhex(
    "53"            # push rbx
    "89f8"          # mov eax, edi
    "89f1"          # mov ecx, esi
    "4989d0"        # mov r8, rdx
    "0fa2"          # cpuid
    "418900"        # mov [r8], eax
    "41895804"      # mov [r8+4], ebx
    "41894808"      # mov [r8+8], ecx
    "4189500c"      # mov [r8+12], edx
    "5b"            # pop rbx
    "c3"            # ret
)
# xgetbv(ecx) -> edx:eax
_XGETBV_CODE = bytes.fromhex(
    "89f9"          # mov ecx, edi
    "0f01d0"        # xgetbv
    "48c1e220"      # shl rdx, 32
    "4809d0"        # or rax, rdx
    "c3"            # ret
)

_KEEP: list = []  # the executable pages stay mapped while their functions may be called

FEATURE_NAMES = ("avx2", "avx512bw", "avx512_vnni", "avx_vnni", "amx_int8", "asimddp", "i8mm")


class _Code:
    """Machine code in an executable page (kept alive with the function pointer)."""

    def __init__(self, code: bytes, restype, argtypes):
        self.buf = mmap.mmap(-1, mmap.PAGESIZE, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)
        self.buf.write(code)
        addr = ctypes.addressof(ctypes.c_char.from_buffer(self.buf))
        self.fn = ctypes.CFUNCTYPE(restype, *argtypes)(addr)
        _KEEP.append(self)


def _x86_cpuid_features() -> dict[str, bool]:
    cpuid = _Code(_CPUID_CODE, None, [ctypes.c_uint32, ctypes.c_uint32, ctypes.POINTER(ctypes.c_uint32)]).fn
    regs = (ctypes.c_uint32 * 4)()

    def q(leaf: int, sub: int = 0) -> tuple[int, int, int, int]:
        cpuid(leaf, sub, regs)
        return regs[0], regs[1], regs[2], regs[3]

    max_leaf = q(0)[0]
    _, _, ecx1, _ = q(1)
    osxsave = bool(ecx1 >> 27 & 1)
    xcr0 = 0
    if osxsave:
        xgetbv = _Code(_XGETBV_CODE, ctypes.c_uint64, [ctypes.c_uint32]).fn
        xcr0 = xgetbv(0)
    os_avx = xcr0 & 0b110 == 0b110                   # XMM, YMM state
    os_avx512 = os_avx and xcr0 & 0b11100000 == 0b11100000   # opmask, ZMM_Hi256, Hi16_ZMM
    os_amx = xcr0 & (0b11 << 17) == (0b11 << 17)     # XTILECFG, XTILEDATA
    ebx7 = ecx7 = edx7 = eax71 = 0
    if max_leaf >= 7:
        _, ebx7, ecx7, edx7 = q(7, 0)
        eax71 = q(7, 1)[0]
    brand = ""
    if q(0x80000000)[0] >= 0x80000004:
        brand = b"".join(
            b"".join(r.to_bytes(4, "little") for r in q(leaf)) for leaf in (0x80000002, 0x80000003, 0x80000004)
        ).split(b"\0", 1)[0].decode("ascii", "replace").strip()
    return {
        "model": brand,
        "avx2": os_avx and bool(ebx7 >> 5 & 1),
        "avx512bw": os_avx512 and bool(ebx7 >> 30 & 1),
        "avx512_vnni": os_avx512 and bool(ecx7 >> 11 & 1),
        "avx_vnni": os_avx and bool(eax71 >> 4 & 1),
        "amx_int8": os_amx and bool(edx7 >> 25 & 1),
        "asimddp": False,
        "i8mm": False,
    }


def _numpy_features() -> dict[str, bool]:
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as f
    except ImportError:  # NumPy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as f
    flags = set()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("flags", "Features")):
                    flags.update(line.split(":", 1)[1].split())
    except OSError:
        pass
    return {
        "model": cpu_model(),
        "avx2": bool(f.get("AVX2")),
        "avx512bw": bool(f.get("AVX512BW")),
        "avx512_vnni": bool(f.get("AVX512VNNI")),
        "avx_vnni": "avx_vnni" in flags,
        "amx_int8": "amx_int8" in flags,
        "asimddp": bool(f.get("ASIMDDP")) or "asimddp" in flags,
        "i8mm": "i8mm" in flags,
    }


@lru_cache(maxsize=1)
def int8_features() -> dict:
    """{"machine", "model", "source", the FEATURE_NAMES as bools, "int32_dot" (a kernel that
    accumulates int8 products in int32 is available), "int16_pairs" (MLAS's kernel here adds
    two products in an int16: AVX2 / AVX-512BW without VNNI, arm64 without dot product: the
    7-bit weight bound is what keeps it exact), "mlas_int8_kernel" (in words)}."""
    machine = platform.machine().lower()
    feats = None
    source = "numpy + /proc/cpuinfo"
    if machine in ("x86_64", "amd64"):
        try:
            feats = _x86_cpuid_features()
            source = "cpuid"
        except (OSError, ValueError, AttributeError, TypeError):  # no executable mapping allowed
            feats = None
    if feats is None:
        feats = _numpy_features()
    x86 = machine in ("x86_64", "amd64")
    int32_dot = feats["avx512_vnni"] or feats["avx_vnni"] or feats["amx_int8"] or feats["asimddp"] or feats["i8mm"]
    if int32_dot:
        kernel = "int32 dot products (VNNI / AVX-VNNI / AMX)" if x86 else "int32 dot products (SDOT/UDOT, SMMLA)"
        pairs = False
    elif x86 and (feats["avx2"] or feats["avx512bw"]):
        kernel, pairs = "VPMADDUBSW: two u8 x s8 products in a saturating int16 (AVX2 / AVX-512BW)", True
    elif x86:
        kernel, pairs = "SSE4.1: operands widened to int16, PMADDWD into int32 (cannot saturate)", False
    else:
        kernel, pairs = "SMULL + SMLAL: two s8 x s8 products in an int16, then SADALP (arm64 without dot product)", True
    return {"machine": machine, "source": source, **feats, "int32_dot": bool(int32_dot), "int16_pairs": pairs,
            "mlas_int8_kernel": kernel}


def describe(feats: dict | None = None) -> str:
    """One line: 'x86_64 (cpuid): avx2 yes, avx512bw no, ...; int8 kernel: int16 pairs'."""
    feats = feats or int8_features()
    names = FEATURE_NAMES[:5] if feats["machine"] in ("x86_64", "amd64") else FEATURE_NAMES[5:]
    items = ", ".join(f"{n} {'yes' if feats[n] else 'no'}" for n in names)
    kind = feats["mlas_int8_kernel"]
    return f"{feats['model'] or feats['machine']} ({feats['machine']}, {feats['source']}): {items}; MLAS int8 kernel: {kind}"


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


if __name__ == "__main__":
    print(describe())
