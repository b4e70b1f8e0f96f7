"""`pdfs doctor`: what this machine has of the toolchain, and what is missing.

Reports Python, the Python packages (from their installed metadata: nothing heavy is
imported, so it is fast and works without torch), the C toolchains, and PlatformIO's core
dir with the offline `tool-scons` package. Exits 0 when the deploy set is complete:
everything needed to build the firmware, flash it and run trials against the board or
the emulator. Training (torch) and the firmware unit tests (cmocka) are reported but
optional. It also reports the CPU's int8 features (AVX2, AVX-512BW, AVX-512 VNNI, AVX-VNNI,
AMX; arm64 dot product and i8mm: which onnxruntime int8 kernel runs here) and whether
onnxruntime's int8 answer for the shipped model equals the int8 reference here.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path

from pdfs_host import __version__
from pdfs_host import cli_options as opt
from pdfs_host.errors import PdfsError

SETUP_HINT = "run `bash scripts/setup.sh`"
MIN_PYTHON = (3, 11)


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    required: bool  # part of the deploy set
    purpose: str  # "" for an informational line
    hint: str = ""


# (distribution, required for deploy, what it is for)
PYTHON_PACKAGES = [
    ("numpy", True, "host maths"),
    ("pyserial", True, "serial link to the board"),
    ("onnxruntime", True, "policy reference inference"),
    ("mcap", True, "trial logs"),
    ("matplotlib", True, "plots"),
    ("click", True, "command line"),
    ("platformio", True, "firmware builds"),
    ("mujoco", False, "reference plant / emulator (extra: plant)"),
    ("scipy", False, "plant fit (extra: plant)"),
    ("onnx", False, "policy export (extra: train)"),
    ("gymnasium", False, "environment API (extra: train)"),
    ("torch", False, "training (extra: train)"),
    ("stable-baselines3", False, "training (extra: train)"),
    ("pytest", False, "tests (extra: dev)"),
    ("unicorn", False, "ARM cycle counts (extra: dev)"),
]

UPLOAD_TOOLS = [("st-flash", "apt-get install stlink-tools"), ("openocd", "apt-get install openocd"),
                ("dfu-util", "apt-get install dfu-util")]


def _pins() -> dict[str, str]:
    """Exact pins of the pdfs distribution: {normalised name: version}."""
    try:
        requires = metadata.requires("pdfs") or []
    except metadata.PackageNotFoundError:
        return {}
    pins = {}
    for req in requires:
        match = re.match(r"^\s*([A-Za-z0-9_.\-]+)\s*==\s*([^\s;,]+)", req)
        if match:
            pins[_norm(match.group(1))] = match.group(2)
    return pins


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def check_python() -> Check:
    ver = sys.version_info
    ok = ver[:2] >= MIN_PYTHON
    return Check(
        "python", ok, f"{platform.python_version()} ({sys.executable})", True, "runs pdfs",
        "" if ok else f"needs Python >= {MIN_PYTHON[0]}.{MIN_PYTHON[1]}",
    )


def check_packages() -> list[Check]:
    pins = _pins()
    checks = []
    for dist, required, purpose in PYTHON_PACKAGES:
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            extra = "train" if "train" in purpose else "dev" if "dev" in purpose else None
            hint = f".venv/bin/pip install -e '.[{extra}]'" if extra else SETUP_HINT
            checks.append(Check(dist, False, "not installed", required, purpose, hint))
            continue
        detail = version
        pin = pins.get(_norm(dist))
        if pin and version.split("+")[0] != pin:
            detail += f" (pinned {pin})"
        checks.append(Check(dist, True, detail, required, purpose))
    return checks


def _first_line(cmd: list[str]) -> str | None:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if out.returncode != 0:
        return None
    lines = (out.stdout or out.stderr).strip().splitlines()
    return lines[0] if lines else ""


def check_compiler(name: str, required: bool, purpose: str, hint: str) -> Check:
    path = shutil.which(name)
    if not path:
        return Check(name, False, "not on PATH", required, purpose, hint)
    line = _first_line([path, "--version"])
    return Check(name, line is not None, line or f"{path} does not run", required, purpose, hint if line is None else "")


def check_cmocka() -> Check:
    hint = "apt-get install libcmocka-dev"
    gcc = shutil.which("gcc")
    if not gcc:
        return Check("cmocka", False, "no gcc to look with", False, "firmware unit tests", hint)
    probe = "#include <stdarg.h>\n#include <stddef.h>\n#include <setjmp.h>\n#include <stdint.h>\n#include <cmocka.h>\n"
    try:
        out = subprocess.run([gcc, "-E", "-x", "c", "-", "-o", os.devnull], input=probe, capture_output=True,
                             text=True, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return Check("cmocka", False, "gcc did not run", False, "firmware unit tests", hint)
    ok = out.returncode == 0
    return Check("cmocka", ok, "cmocka.h found" if ok else "cmocka.h not found", False, "firmware unit tests",
                 "" if ok else hint)


def pio_dirs() -> tuple[Path, Path]:
    """PlatformIO's core dir and packages dir, resolved as PlatformIO does from the environment."""
    core = Path(os.environ.get("PLATFORMIO_CORE_DIR") or Path.home() / ".platformio")
    packages = Path(os.environ.get("PLATFORMIO_PACKAGES_DIR") or core / "packages")
    return core, packages


def check_platformio() -> list[Check]:
    core, packages = pio_dirs()
    checks = [Check("platformio core dir", True, str(core) + ("" if core.is_dir() else " (not created yet)"),
                    False, "")]
    try:
        from platformio.dependencies import get_core_dependencies
        from platformio.package.manager.tool import ToolPackageManager
        from platformio.package.meta import PackageSpec
    except ImportError:
        checks.append(Check("tool-scons", False, "PlatformIO not importable", True, "every PlatformIO build",
                            SETUP_HINT))
        return checks
    req = get_core_dependencies()["tool-scons"]
    pkg = ToolPackageManager(str(packages)).get_package(PackageSpec(owner="platformio", name="tool-scons",
                                                                    requirements=req))
    if pkg is None:
        checks.append(Check("tool-scons", False, f"not provisioned (PlatformIO asks {req}) in {packages}", True,
                            "every PlatformIO build", "run `.venv/bin/python scripts/pio_offline.py`"))
    else:
        origin = "offline stand-in" if (Path(pkg.path) / ".pdfs-offline").is_file() else "from the registry"
        checks.append(Check("tool-scons", True, f"{pkg.metadata.version} at {pkg.path} ({origin})", True,
                            "every PlatformIO build"))
    return checks


def check_upload_tools() -> Check:
    found = [name for name, _ in UPLOAD_TOOLS if shutil.which(name)]
    hint = "" if found else "for a real board: " + "; or ".join(h for _, h in UPLOAD_TOOLS)
    return Check("upload tool", bool(found), ", ".join(found) if found else "none of st-flash, openocd, dfu-util",
                 False, "flashing a real board", hint)


SHIPPED_MODELS = Path(__file__).resolve().parents[3] / "models"
ORT_CHECK_INPUTS = 5000


def check_cpu_int8() -> list[Check]:
    """The CPU's int8 features, and onnxruntime vs the int8 reference on the shipped model."""
    from pdfs_core import cpu_features

    feats = cpu_features.int8_features()
    checks = [Check("cpu int8", True, cpu_features.describe(feats), False, "")]
    int8_onnx, blob = SHIPPED_MODELS / "policy_int8.onnx", SHIPPED_MODELS / "policy.bin"
    purpose = "onnxruntime int8 = the board's arithmetic here"
    if not (int8_onnx.is_file() and blob.is_file()):
        checks.append(Check("int8 exactness", False, f"no shipped model at {SHIPPED_MODELS}", False, purpose,
                            "run from a checkout that has models/"))
        return checks
    try:
        from pdfs_core.artifacts import ort_check

        res = ort_check.compare(int8_onnx, blob, n=ORT_CHECK_INPUTS, seed=0)
    except (ImportError, PdfsError) as exc:
        checks.append(Check("int8 exactness", False, f"not checked: {exc}", False, purpose, SETUP_HINT))
        return checks
    ok = res["mismatches"] == 0
    detail = (f"onnxruntime {res['onnxruntime']} vs the int8 reference on models/policy.bin: "
              f"{res['mismatches']} of {res['inputs']} inputs differ")
    hint = "" if ok else "re-export the policy with this checkout's `pdfs export` (7-bit weights); see docs/export.md"
    checks.append(Check("int8 exactness", ok, detail, False, purpose, hint))
    return checks


def run_checks() -> list[Check]:
    checks = [check_python()]
    checks += check_packages()
    checks.append(check_compiler("arm-none-eabi-gcc", True, "board firmware",
                                 "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"))
    checks.append(check_compiler("gcc", True, "emulator firmware library", "apt-get install gcc"))
    checks.append(check_cmocka())
    checks += check_platformio()
    checks.append(check_upload_tools())
    checks.append(check_compiler("qemu-x86_64", False, "int8 exactness tests on CPUs without VNNI",
                                 "apt-get install qemu-user"))
    checks.append(check_compiler("qemu-system-arm", False, "the board ELF under QEMU (pdfs emulate --qemu)",
                                 "apt-get install qemu-system-arm"))
    checks += check_cpu_int8()
    return checks


@opt.command("doctor", help=__doc__.split("\n\n")[0])
@opt.json_option("the checks")
def command(**params) -> int:
    return run(opt.as_args(params))


def run(args) -> int:
    checks = run_checks()
    missing = [c for c in checks if c.required and not c.ok]
    if args.json:
        from pdfs_core import cpu_features

        print(json.dumps({"version": __version__, "deploy_complete": not missing,
                          "cpu_int8": cpu_features.int8_features(),
                          "checks": [asdict(c) for c in checks]}, indent=2))
    else:
        print(f"pdfs {__version__} doctor")
        width = max(len(c.name) for c in checks)
        for c in checks:
            state = "ok" if c.ok else ("MISSING" if c.required else "absent")
            line = f"  {state:<8} {c.name:<{width}}  {c.detail}"
            if not c.required and c.purpose:
                line += f"   [optional: {c.purpose}]"
            if c.hint and not c.ok:
                line += f"  -> {c.hint}"
            print(line)
        print("deploy set: " + ("complete" if not missing else "incomplete"))
    sys.stdout.flush()
    if missing:
        raise PdfsError(
            "deploy set incomplete: missing " + ", ".join(c.name for c in missing),
            hint=SETUP_HINT,
        )
    return 0
