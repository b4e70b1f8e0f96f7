#!/usr/bin/env python3
"""Instruction counts of firmware functions of the real ARM build, run in unicorn.

Compiles firmware/src/core (with the compiled-in policy, firmware/src/generated/
policy_default.h) for the Cortex-M4F with the board env's compiler and flags
(arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -Os, as
platformio.ini's blackpill_f411ce), plus bench/firmware_cost/ (entry points and a memory-only
HAL), loads the ELF into unicorn (UC_MODE_THUMB | UC_MODE_MCLASS, Cortex-M4) and counts
the instructions each call executes with a code hook. Counts are instructions, not cycles.

Measured units (targets from issue 3):
  inference_instructions     pdfs_policy_infer() of the shipped network         <= 12,000
  cpg_servo_instructions     one 1 kHz CPG tick + one servo frame update        <=  1,500
  sample_frame_instructions  one 100 Hz sample (drivers) + its TELEMETRY frame  <=  4,000
Each figure is the median over repeated calls (inference: over the shipped test vectors,
models/vectors.json); min and max are reported too. The ARM inference output is checked
against those vectors (actions and int8 codes): any mismatch is an error (exit 1).

Usage: python bench/firmware_cost.py [--json] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH_DIR = ROOT / "bench" / "firmware_cost"
CC = "arm-none-eabi-gcc"
# the board env's flags (platformio.ini [env:blackpill_f411ce] + tools/pio-platforms/armnone)
CFLAGS = [
    "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
    "-std=c11", "-Wall", "-Wextra", "-Werror", "-Os", "-g",
    "-ffunction-sections", "-fdata-sections", "-fno-common",
    "-DPDFS_TARGET_STM32F411=1", "-DSTM32F411xE",
]
TARGETS = {"inference_instructions": 12000, "cpg_servo_instructions": 1500,
           "sample_frame_instructions": 4000}
RETURN_ADDR = 0x0807FFF0  # a halt address in flash the emulated calls return to
STACK_TOP = 0x20040000


class BenchError(Exception):
    pass


def build(workdir: Path) -> Path:
    if shutil.which(CC) is None:
        raise BenchError(f"{CC} not found: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi")
    header = ROOT / "firmware" / "src" / "generated" / "policy_default.h"
    if not header.exists():
        raise BenchError(f"{header.relative_to(ROOT)} missing: run `pdfs export` (the compiled-in policy)")
    sources = sorted((ROOT / "firmware" / "src" / "core").glob("*.c"))
    sources += [BENCH_DIR / "bench_target.c", BENCH_DIR / "bench_hal.c"]
    elf = workdir / "bench.elf"
    cmd = [CC, *CFLAGS, "-I", str(ROOT / "firmware" / "include"), "-I", str(ROOT / "firmware" / "src"),
           *map(str, sources), "-T", str(BENCH_DIR / "bench.ld"), "-nostartfiles",
           "--specs=nano.specs", "--specs=nosys.specs", "-Wl,--gc-sections", "-Wl,--no-warn-rwx-segments",
           "-Wl,-u,bench_infer", "-Wl,-u,bench_infer_plain", "-Wl,-u,bench_cpg_servo",
           "-Wl,-u,bench_sample_frame", "-Wl,-u,g_obs", "-Wl,-u,g_act", "-Wl,-u,g_codes",
           "-o", str(elf), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BenchError("ARM build failed:\n" + res.stderr[-4000:])
    return elf


def symbols(elf: Path) -> dict[str, int]:
    out = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    table = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3:
            table[parts[2]] = int(parts[0], 16)
    return table


def load_segments(elf: Path):
    """PT_LOAD segments (vaddr, bytes, memsz) of a little-endian ELF32."""
    data = elf.read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 1:
        raise BenchError(f"{elf} is not an ELF32 file")
    e_phoff, = struct.unpack_from("<I", data, 28)
    e_phentsize, e_phnum = struct.unpack_from("<HH", data, 42)
    segs = []
    for i in range(e_phnum):
        p_type, p_offset, p_vaddr, _p_paddr, p_filesz, p_memsz, _f, _a = struct.unpack_from(
            "<IIIIIIII", data, e_phoff + i * e_phentsize)
        if p_type == 1 and p_memsz > 0:
            segs.append((p_vaddr, data[p_offset:p_offset + p_filesz], p_memsz))
    return segs


class Machine:
    def __init__(self, elf: Path):
        from unicorn import UC_ARCH_ARM, UC_HOOK_CODE, UC_MODE_MCLASS, UC_MODE_THUMB, Uc
        from unicorn.arm_const import UC_CPU_ARM_CORTEX_M4

        self.uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        self.uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M4)
        self.uc.mem_map(0x08000000, 512 * 1024)
        self.uc.mem_map(0x20000000, 256 * 1024)
        for vaddr, blob, memsz in load_segments(elf):
            self.uc.mem_write(vaddr, blob + b"\0" * (memsz - len(blob)))
        self.uc.mem_write(RETURN_ADDR, b"\x00\xbf" * 8)  # NOPs: the stop address
        self.sym = symbols(elf)
        self.count = 0

        def on_code(_uc, _addr, _size, _data):
            self.count += 1

        self.uc.hook_add(UC_HOOK_CODE, on_code)
        self._enable_fpu()

    def _enable_fpu(self):
        from unicorn.arm_const import UC_ARM_REG_CONTROL, UC_ARM_REG_FPEXC

        # CPACR is not a memory-mapped register in unicorn: enable the VFP as the startup
        # code's CPACR write does (FPEXC.EN), with CONTROL.FPCA clear
        try:
            self.uc.reg_write(UC_ARM_REG_FPEXC, 0x40000000)
        except Exception:  # noqa: BLE001 - older unicorn builds: the FPU is on by default
            pass
        self.uc.reg_write(UC_ARM_REG_CONTROL, 0)

    def call(self, name: str) -> tuple[int, int]:
        """Runs name() to its return; (instructions, r0)."""
        from unicorn.arm_const import UC_ARM_REG_LR, UC_ARM_REG_R0, UC_ARM_REG_SP

        if name not in self.sym:
            raise BenchError(f"symbol {name} not in the bench ELF")
        self.uc.reg_write(UC_ARM_REG_SP, STACK_TOP)
        self.uc.reg_write(UC_ARM_REG_LR, RETURN_ADDR | 1)
        self.count = 0
        self.uc.emu_start(self.sym[name] | 1, RETURN_ADDR, count=50_000_000)
        r0 = self.uc.reg_read(UC_ARM_REG_R0)
        return self.count, r0 - (1 << 32) if r0 & 0x80000000 else r0

    def write_floats(self, name: str, values):
        self.uc.mem_write(self.sym[name], struct.pack(f"<{len(values)}f", *values))

    def read_floats(self, name: str, n: int):
        return list(struct.unpack(f"<{n}f", self.uc.mem_read(self.sym[name], 4 * n)))

    def read_i8(self, name: str, n: int):
        return list(struct.unpack(f"<{n}b", self.uc.mem_read(self.sym[name], n)))


def summary(counts: list[int]) -> dict:
    return {"median": int(statistics.median(counts)), "min": min(counts), "max": max(counts), "calls": len(counts)}


def measure(elf: Path) -> dict:
    m = Machine(elf)
    _, rc = m.call("bench_setup")
    if rc != 0:
        raise BenchError(f"bench_setup failed ({rc}): the compiled-in policy or the sensor setup was refused")

    vec_path = ROOT / "models" / "vectors.json"
    vectors = json.loads(vec_path.read_text())
    dims = vectors["dims"]
    n_codes = sum(dims[1:])
    infer_counts, mismatches, checked = [], 0, 0
    first_bad = None
    for i, v in enumerate(vectors["vectors"]):
        m.write_floats("g_obs", v["obs"])
        n, rc = m.call("bench_infer_plain")
        if rc != 0:
            raise BenchError(f"pdfs_policy_infer returned {rc} on vector {i}")
        infer_counts.append(n)
        _, _ = m.call("bench_infer")  # with codes_out, for the check
        act = m.read_floats("g_act", dims[-1])
        codes = m.read_i8("g_codes", n_codes)
        want_codes = [c for layer in v["codes"] for c in layer]
        want_act = [struct.unpack("<f", struct.pack("<f", a))[0] for a in v["action"]]
        checked += 1
        if codes != want_codes or act != want_act:
            mismatches += 1
            if first_bad is None:
                first_bad = (i, act, want_act)

    cpg = [m.call("bench_cpg_servo")[0] for _ in range(1000)]
    sample = [m.call("bench_sample_frame")[0] for _ in range(200)]

    header = (ROOT / "firmware" / "src" / "generated" / "policy_default.h").read_text()
    untrained = "#define PDFS_POLICY_DEFAULT_UNTRAINED 1" in header
    figures = {
        "inference_instructions": summary(infer_counts)["median"],
        "cpg_servo_instructions": summary(cpg)["median"],
        "sample_frame_instructions": summary(sample)["median"],
    }
    result = {
        **figures,
        "network_shape": "-".join(str(d) for d in dims),
        "inference": summary(infer_counts),
        "cpg_servo": summary(cpg),
        "sample_frame": summary(sample),
        "targets": TARGETS,
        "within_targets": {k: figures[k] <= t for k, t in TARGETS.items()},
        "vectors_checked": checked,
        "vector_mismatches": mismatches,
        "policy_hash": vectors.get("policy_hash"),
        "policy_untrained": untrained,
        "toolchain": subprocess.run([CC, "-dumpversion"], capture_output=True, text=True).stdout.strip(),
        "cflags": " ".join(CFLAGS),
        "emulator": "unicorn " + __import__("unicorn").__version__ + " Cortex-M4 (instructions, not cycles)",
    }
    if first_bad is not None:
        result["first_mismatch"] = {"vector": first_bad[0], "arm": first_bad[1], "expected": first_bad[2]}
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--keep", type=Path, help="keep the bench ELF in this directory")
    args = ap.parse_args(argv)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            elf = build(Path(tmp))
            if args.keep:
                args.keep.mkdir(parents=True, exist_ok=True)
                shutil.copy(elf, args.keep / "bench.elf")
            result = measure(elf)
    except BenchError as exc:
        print(f"firmware_cost: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"ARM build: arm-none-eabi-gcc {result['toolchain']}, {result['cflags']}")
        print(f"policy {result['policy_hash']} ({result['network_shape']})"
              + (" [untrained placeholder]" if result["policy_untrained"] else ""))
        for key, label in (("inference", "inference"), ("cpg_servo", "CPG tick + servo frame"),
                           ("sample_frame", "100 Hz sample + TELEMETRY frame")):
            s = result[key]
            target = TARGETS[f"{key}_instructions"]
            print(f"  {label:34s} median {s['median']:6d}  (min {s['min']}, max {s['max']}, "
                  f"{s['calls']} calls)  target <= {target}  {'ok' if s['median'] <= target else 'OVER'}")
        print(f"  ARM inference vs models/vectors.json: {result['vectors_checked']} vectors, "
              f"{result['vector_mismatches']} mismatches")
    return 1 if result["vector_mismatches"] else 0


if __name__ == "__main__":
    sys.exit(main())
