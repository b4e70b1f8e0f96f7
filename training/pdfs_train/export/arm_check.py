"""The policy kernel built for Cortex-M4F and run under unicorn: bit-exactness on the ARM
build (the DSP path: SXTB16/SMLAD, VCVTR) and its instruction count.

Cross-compiles firmware/src/core/policy.c + crc.c + firmware/tools/policy_check/arm_entry.c
with arm-none-eabi-gcc (-mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard, the board's
-Os by default), loads the ELF into unicorn (UC_MODE_THUMB | UC_MODE_MCLASS, Cortex-M4),
and calls arm_load / arm_infer directly. The instruction count is of one
`pdfs_policy_infer` call with codes_out NULL (how the firmware calls it), counted with a
code hook: instructions, not cycles. The performance benchmark lives in bench/ (the
firmware's); this module is the correctness check and a measuring tool:

    python -m pdfs_train.export.arm_check models/vectors.json [-O2]
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pdfs_core.errors import PdfsError
from pdfs_train.export.c_check import repo_root

CC = "arm-none-eabi-gcc"
ARCH = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")
SOURCES = ("firmware/tools/policy_check/arm_entry.c", "firmware/src/core/policy.c", "firmware/src/core/crc.c")
STACK_TOP = 0x20020000
RETURN_ADDR = 0x0807FFF0  # in mapped flash, never executed: emulation stops there


def available() -> str | None:
    """None if the ARM check can run, else why not."""
    if shutil.which(CC) is None:
        return f"{CC} not found (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)"
    try:
        import elftools  # noqa: F401
        import unicorn  # noqa: F401
    except ImportError as exc:
        return f"{exc.name} is not installed (pip install -e '.[dev]')"
    return None


def build(out_dir: Path, opt: str = "-Os") -> Path:
    root = repo_root()
    elf = Path(out_dir) / f"policy_arm{opt}.elf"
    cmd = [
        CC, *ARCH, "-std=c11", opt, "-g", "-Wall", "-Wextra", "-Werror", "-ffunction-sections", "-fdata-sections",
        "-I", str(root / "firmware/include"), *(str(root / s) for s in SOURCES),
        "-nostartfiles", "--specs=nano.specs", "-Wl,--gc-sections", "-Wl,-e,arm_infer", "-Wl,-u,arm_load",
        "-T", str(root / "firmware/tools/policy_check/arm_check.ld"), "-o", str(elf),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise PdfsError("cross-compiling the policy kernel failed:\n" + proc.stderr.strip())
    return elf


@dataclass
class ArmRun:
    actions: np.ndarray
    codes: np.ndarray
    instructions: list[int]


class ArmKernel:
    def __init__(self, elf: Path):
        from elftools.elf.elffile import ELFFile
        from unicorn import UC_ARCH_ARM, UC_MODE_MCLASS, UC_MODE_THUMB, Uc
        from unicorn import arm_const as arm

        self._arm = arm
        self.uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        self.uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M4)
        self.uc.mem_map(0x08000000, 512 * 1024)
        self.uc.mem_map(0x20000000, 128 * 1024)
        with open(elf, "rb") as fh:
            ef = ELFFile(fh)
            for seg in ef.iter_segments():
                if seg["p_type"] == "PT_LOAD" and seg["p_filesz"]:
                    self.uc.mem_write(seg["p_vaddr"], seg.data())
            symtab = ef.get_section_by_name(".symtab")
            self.sym = {s.name: s["st_value"] for s in symtab.iter_symbols() if s.name}
            self.size = {s.name: s["st_size"] for s in symtab.iter_symbols() if s.name}
        # FPU on: CPACR CP10/CP11 full access, FPEXC.EN; FPSCR default (round to nearest even)
        self.uc.reg_write(arm.UC_ARM_REG_C1_C0_2, 0x00F00000)
        self.uc.reg_write(arm.UC_ARM_REG_FPEXC, 0x40000000)
        self._count = 0
        self._counting = False
        self._infer_lo = self.sym["pdfs_policy_infer"] & ~1
        self.uc.hook_add(__import__("unicorn").UC_HOOK_CODE, self._on_code)

    def _on_code(self, uc, address, size, user):
        if self._counting:
            self._count += 1

    def call(self, name: str, *args: int, count: bool = False) -> tuple[int, int]:
        arm = self._arm
        for reg, value in zip((arm.UC_ARM_REG_R0, arm.UC_ARM_REG_R1, arm.UC_ARM_REG_R2, arm.UC_ARM_REG_R3), args):
            self.uc.reg_write(reg, value & 0xFFFFFFFF)
        self.uc.reg_write(arm.UC_ARM_REG_SP, STACK_TOP)
        self.uc.reg_write(arm.UC_ARM_REG_LR, RETURN_ADDR | 1)
        self._count, self._counting = 0, count
        self.uc.emu_start(self.sym[name] | 1, RETURN_ADDR, count=50_000_000)
        self._counting = False
        ret = self.uc.reg_read(arm.UC_ARM_REG_R0)
        return struct.unpack("<i", struct.pack("<I", ret))[0], self._count

    def load(self, blob: bytes | None) -> int:
        if blob is not None:
            self.uc.mem_write(self.sym["arm_blob"], blob)
        rc, _ = self.call("arm_load", 0 if blob is None else len(blob))
        return rc

    def run(self, obs: np.ndarray, dims, count_instructions: bool = True) -> ArmRun:
        n_codes = sum(dims[1:])
        actions = np.zeros((len(obs), dims[-1]), np.float32)
        codes = np.zeros((len(obs), n_codes), np.int8)
        counts = []
        for i, row in enumerate(np.asarray(obs, dtype="<f4")):
            self.uc.mem_write(self.sym["arm_obs"], row.tobytes())
            rc, _ = self.call("arm_infer", 1)
            if rc != 0:
                raise PdfsError(f"pdfs_policy_infer returned {rc} on the ARM build")
            actions[i] = np.frombuffer(self.uc.mem_read(self.sym["arm_action"], 4 * dims[-1]), "<f4")
            codes[i] = np.frombuffer(self.uc.mem_read(self.sym["arm_codes"], n_codes), np.int8)
            if count_instructions:
                # the deployment call (codes_out NULL), counted from entry to return
                _, n = self.call("arm_infer", 0, count=True)
                counts.append(n)
        return ArmRun(actions, codes, counts)


def check_vectors(vectors_json: Path, opt: str = "-Os") -> dict:
    """Runs the ARM build on the policy.bin beside vectors_json and compares its codes and
    actions with the vectors'."""
    vectors_json = Path(vectors_json)
    doc = json.loads(vectors_json.read_text())
    blob = (vectors_json.parent / "policy.bin").read_bytes()
    dims = doc["dims"]
    obs = np.array([v["obs"] for v in doc["vectors"]], dtype=np.float32)
    exp_actions = np.array([v["action"] for v in doc["vectors"]], dtype=np.float32)
    exp_codes = np.array([[c for layer in v["codes"] for c in layer] for v in doc["vectors"]], dtype=np.int8)
    with tempfile.TemporaryDirectory(prefix="pdfs-arm-") as tmp:
        kernel = ArmKernel(build(Path(tmp), opt))
    rc = kernel.load(blob)
    if rc != 0:
        raise PdfsError(f"the ARM build refused {vectors_json.parent / 'policy.bin'} with {rc}")
    res = kernel.run(obs, dims)
    bad = (res.actions.view(np.uint32) != exp_actions.view(np.uint32)).any(axis=1) | (res.codes != exp_codes).any(axis=1)
    return {
        "opt": opt,
        "vectors": len(obs),
        "arm_vs_ref_mismatches": int(bad.sum()),
        "instructions_median": int(np.median(res.instructions)),
        "instructions_max": int(max(res.instructions)),
        "instructions_min": int(min(res.instructions)),
        "infer_code_bytes": int(sum(kernel.size.get(n, 0) for n in ("pdfs_policy_infer", "infer_dsp", "infer_plain"))),
    }


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    opt = next((a for a in args if a.startswith("-O")), "-Os")
    paths = [a for a in args if not a.startswith("-O")]
    why = available()
    if why:
        print(f"arm_check: {why}", file=sys.stderr)
        return 2
    print(json.dumps(check_vectors(Path(paths[0] if paths else "models/vectors.json"), opt), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
