"""ctypes binding of the firmware's simulation seam (firmware/include/pdfs/sim_api.h).

The emulator runs the firmware's own C code: the host build with the simulation HAL,
`pio run -e emulator` -> `.pio/build/emulator/libpdfs_fw.so`. `locate_library()` finds it
and (re)builds it when it is missing or older than any firmware source, header or
platformio.ini; `FirmwareLib` loads it and exposes the seam as Python methods.

The firmware keeps its state in C globals, so one loaded copy of the library is one board.
`FirmwareLib(private_copy=True)` loads a private copy of the file (its own globals), for a
second board in the same process; the emulator proper runs one board per process.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pdfs_host.console import note
from pdfs_host.errors import PdfsError

SIM_API_VERSION = 2          # PDFS_SIM_API_VERSION in sim_api.h
DEV_IMU, DEV_POWER = 0, 1    # enum pdfs_sim_device
FAULT_NONE, FAULT_NACK, FAULT_HANG = 0, 1, 2   # enum pdfs_sim_fault
RESET_REASONS = {0: "power-on", 1: "watchdog", 2: "software", 3: "external pin", 4: "brown-out", 5: "unknown",
                 6: "CPU fault"}           # the reset reasons reset() and reset_count() take

LIB_NAME = "libpdfs_fw.so"
ENV_NAME = "emulator"
DEFAULT_BAUD = 115200        # HAL_UART_BAUD's default (firmware/src/hal/hal.h, protocol.md)


def repo_root() -> Path:
    """The checkout that holds platformio.ini (PDFS_ROOT overrides)."""
    env = os.environ.get("PDFS_ROOT")
    if env:
        return Path(env).resolve()
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "platformio.ini").is_file() and (parent / "firmware").is_dir():
            return parent
    raise PdfsError("cannot find the PD-FS checkout (platformio.ini, firmware/) above "
                    f"{here.parent}", hint="set PDFS_ROOT to the repository root, or PDFS_FW_LIB to a built libpdfs_fw.so")


def _build_dir(root: Path, baud: int | None) -> Path:
    if baud is None or baud == DEFAULT_BAUD:
        return root / ".pio" / "build"
    return root / ".pio" / f"build-baud{baud}"


def default_library_path(root: Path | None = None, baud: int | None = None) -> Path:
    """`.pio/build/emulator/libpdfs_fw.so`; for another UART rate (the rate is part of the
    firmware build, HAL_UART_BAUD) a variant built in `.pio/build-baud<B>/`."""
    return _build_dir(root or repo_root(), baud) / ENV_NAME / LIB_NAME


def _sources(root: Path) -> list[Path]:
    files = [root / "platformio.ini"]
    for sub in ("firmware/src", "firmware/include"):
        base = root / sub
        if base.is_dir():
            files.extend(p for p in base.rglob("*") if p.suffix in (".c", ".h", ".ld", ".inc"))
    return files


def stale_reason(lib: Path, root: Path) -> str | None:
    """Why `lib` must be rebuilt (missing, or older than a named source), or None."""
    if not lib.is_file():
        return f"{lib} does not exist"
    built = lib.stat().st_mtime
    newest = max(_sources(root), key=lambda p: p.stat().st_mtime if p.exists() else 0.0)
    if newest.exists() and newest.stat().st_mtime > built:
        return f"{newest.relative_to(root)} is newer than {lib.name}"
    return None


def _pio_command() -> list[str]:
    candidate = Path(sys.executable).parent / "pio"
    if candidate.is_file():
        return [str(candidate)]
    found = shutil.which("pio") or shutil.which("platformio")
    if found:
        return [found]
    raise PdfsError("PlatformIO (`pio`) not found, needed to build the emulator firmware",
                    hint="run `bash scripts/setup.sh` (installs the dev tools into .venv)")


def build_library(root: Path | None = None, *, baud: int | None = None, quiet: bool = True) -> Path:
    """Runs `pio run -e emulator` (with HAL_UART_BAUD=baud in its own build folder for a
    non-default rate); returns the library path or raises PdfsError with the log tail."""
    root = root or repo_root()
    if baud is not None and not 1200 <= baud <= 4_000_000:
        raise PdfsError(f"--baud {baud} is not a UART rate this firmware can be built for",
                        hint="use 1200..4000000, e.g. 115200 (the default) or 230400")
    lib = default_library_path(root, baud)
    lock_path = root / ".pio" / "emulator-build.lock"
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)     # concurrent emulators/tests build once
        if stale_reason(lib, root) is None:
            return lib
        cmd = _pio_command() + ["run", "-e", ENV_NAME]
        env = dict(os.environ)
        env.setdefault("PLATFORMIO_SETTING_ENABLE_TELEMETRY", "no")
        env.setdefault("PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL", "3650")
        shown = " ".join(cmd)
        if baud is not None and baud != DEFAULT_BAUD:
            env["PLATFORMIO_BUILD_DIR"] = str(_build_dir(root, baud))
            env["PLATFORMIO_BUILD_FLAGS"] = f"-DHAL_UART_BAUD={int(baud)}u"
            shown = f"PLATFORMIO_BUILD_DIR={env['PLATFORMIO_BUILD_DIR']} PLATFORMIO_BUILD_FLAGS={env['PLATFORMIO_BUILD_FLAGS']} {shown}"
        if not quiet:
            note(f"building the emulator firmware: {shown}")
        proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, env=env)
        if proc.returncode != 0 and "sconsign" in proc.stdout + proc.stderr:
            # another build of the same folder (outside this lock) raced ours: once more
            time.sleep(1.0)
            proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, env=env)
        if proc.returncode != 0 or not lib.is_file():
            tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
            raise PdfsError(f"building the emulator firmware failed (`{shown}` exit {proc.returncode}):\n{tail}",
                            hint=f"fix the firmware build error above; `{shown}` reproduces it")
        # scons may keep the old mtime when the output is unchanged: mark it fresh
        os.utime(lib, None)
    return lib


def locate_library(*, baud: int | None = None, build: bool = True, quiet: bool = True) -> Path:
    """The firmware library to load: PDFS_FW_LIB if set, else the checkout's emulator build
    (for `baud`), built or rebuilt first when missing or stale (`build=False`: fail instead)."""
    env = os.environ.get("PDFS_FW_LIB")
    if env:
        path = Path(env)
        if not path.is_file():
            raise PdfsError(f"PDFS_FW_LIB={env} is not a file", hint="unset it to use the checkout's build")
        return path
    root = repo_root()
    lib = default_library_path(root, baud)
    reason = stale_reason(lib, root)
    if reason is None:
        return lib
    if not build:
        raise PdfsError(f"the emulator firmware needs a build: {reason}",
                        hint="run `.venv/bin/pio run -e emulator`")
    return build_library(root, baud=baud, quiet=quiet)


class FirmwareLib:
    """One simulated board: the loaded library and typed wrappers of sim_api.h."""

    def __init__(self, path: Path | str | None = None, *, private_copy: bool = False) -> None:
        path = Path(path) if path is not None else locate_library()
        self.source_path = path            # the library file (self.path: what was loaded)
        self._tmpdir = None
        if private_copy:
            self._tmpdir = tempfile.TemporaryDirectory(prefix="pdfs-fw-")
            copy = Path(self._tmpdir.name) / LIB_NAME
            shutil.copy2(path, copy)
            path = copy
        self.path = path
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as exc:
            raise PdfsError(f"cannot load the emulator firmware {path}: {exc}",
                            hint="rebuild it with `.venv/bin/pio run -e emulator`") from exc
        missing = [name for name in _SIGNATURES if not hasattr(lib, name)]
        if missing:
            raise PdfsError(f"{path} lacks the simulation seam ({', '.join(missing)})",
                            hint="it is not an emulator build of this firmware: `.venv/bin/pio run -e emulator`")
        for name, (restype, argtypes) in _SIGNATURES.items():
            fn = getattr(lib, name)
            fn.restype = restype
            fn.argtypes = argtypes
        self._lib = lib
        version = lib.pdfs_sim_api_version()
        if version != SIM_API_VERSION:
            raise PdfsError(f"{path} has simulation API version {version}, this emulator speaks {SIM_API_VERSION}",
                            hint="rebuild the firmware and the host tools from the same checkout")
        self._rx_buf = ctypes.create_string_buffer(4096)
        self._tx_buf = ctypes.create_string_buffer(8192)
        self._servo = (ctypes.c_uint16 * 3)()
        # float32 numpy buffers shared with ctypes arrays: one numpy cast per call, no
        # per-element conversion
        self._np_sf = np.zeros(3, dtype=np.float32)
        self._np_w = np.zeros(3, dtype=np.float32)
        self._f3a = (ctypes.c_float * 3).from_buffer(self._np_sf)
        self._f3b = (ctypes.c_float * 3).from_buffer(self._np_w)
        # bound C functions, looked up once (the lockstep loop calls these thousands of times a second)
        self._advance = lib.pdfs_sim_advance_us
        self._time = lib.pdfs_sim_time_us
        self._uart_rx = lib.pdfs_sim_uart_rx
        self._uart_tx = lib.pdfs_sim_uart_tx
        self._servo_us = lib.pdfs_sim_servo_us
        self._set_imu = lib.pdfs_sim_set_imu
        self._set_power = lib.pdfs_sim_set_power

    # -- lifecycle -------------------------------------------------------------------------
    def init(self, flash_path: str | os.PathLike | None, seed: int) -> None:
        arg = None if flash_path is None else os.fsencode(os.fspath(flash_path))
        rc = self._lib.pdfs_sim_init(arg, seed & 0xFFFFFFFF)
        if rc != 0:
            raise PdfsError(f"the emulator firmware failed to start (pdfs_sim_init returned {rc})",
                            hint=f"check that the flash file {flash_path} is writable" if flash_path else None)

    def reset(self, reason: int) -> None:
        self._lib.pdfs_sim_reset(int(reason))

    def cpu_fault(self, exception: int, pc: int) -> None:
        """A CPU fault as the board's handlers treat it: recorded, then reset (reason 6)."""
        self._lib.pdfs_sim_fault(int(exception), int(pc))

    # -- time ------------------------------------------------------------------------------
    def advance_us(self, us: int) -> None:
        self._advance(us)

    def time_us(self) -> int:
        return self._time()

    # -- UART ------------------------------------------------------------------------------
    def uart_rx(self, data: bytes) -> int:
        """Offers host bytes to the board's RX line; returns how many it accepted."""
        if not data:
            return 0
        return self._uart_rx(data, len(data))

    def uart_tx(self) -> bytes:
        """The bytes that have left the board's TX pin since the last call."""
        out = []
        while True:
            n = self._uart_tx(self._tx_buf, len(self._tx_buf))
            if n:
                out.append(self._tx_buf.raw[:n])
            if n < len(self._tx_buf):
                break
        return b"".join(out)

    def uart_baud(self) -> int:
        return self._lib.pdfs_sim_uart_baud()

    # -- devices ---------------------------------------------------------------------------
    def servo_us(self) -> tuple[int, int, int]:
        self._servo_us(self._servo)
        s = self._servo
        return (s[0], s[1], s[2])

    def set_imu(self, specific_force, gyro, temp_c: float) -> None:
        self._np_sf[:] = specific_force
        self._np_w[:] = gyro
        self._set_imu(self._f3a, self._f3b, float(temp_c))

    def set_power(self, bus_v: float, current_a: float) -> None:
        self._set_power(float(bus_v), float(current_a))

    def fault_device(self, device: int, fault: int) -> None:
        self._lib.pdfs_sim_fault_device(int(device), int(fault))

    def stall_ms(self, ms: int) -> None:
        self._lib.pdfs_sim_stall_ms(int(ms))

    def reset_count(self, reason: int) -> int:
        return self._lib.pdfs_sim_reset_count(int(reason))

    def close(self) -> None:
        """Forgets the private copy's file (the mapping stays until the process exits)."""
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None


_u8p = ctypes.c_char_p
_f3 = ctypes.POINTER(ctypes.c_float)
_SIGNATURES = {
    "pdfs_sim_api_version": (ctypes.c_int, []),
    "pdfs_sim_init": (ctypes.c_int, [ctypes.c_char_p, ctypes.c_uint32]),
    "pdfs_sim_reset": (None, [ctypes.c_int]),
    "pdfs_sim_fault": (None, [ctypes.c_int, ctypes.c_uint32]),
    "pdfs_sim_advance_us": (None, [ctypes.c_uint32]),
    "pdfs_sim_time_us": (ctypes.c_uint64, []),
    "pdfs_sim_uart_rx": (ctypes.c_size_t, [ctypes.c_char_p, ctypes.c_size_t]),
    "pdfs_sim_uart_tx": (ctypes.c_size_t, [ctypes.c_char_p, ctypes.c_size_t]),
    "pdfs_sim_uart_baud": (ctypes.c_uint32, []),
    "pdfs_sim_servo_us": (None, [ctypes.POINTER(ctypes.c_uint16)]),
    "pdfs_sim_set_imu": (None, [_f3, _f3, ctypes.c_float]),
    "pdfs_sim_set_power": (None, [ctypes.c_float, ctypes.c_float]),
    "pdfs_sim_fault_device": (None, [ctypes.c_int, ctypes.c_int]),
    "pdfs_sim_stall_ms": (None, [ctypes.c_uint32]),
    "pdfs_sim_reset_count": (ctypes.c_uint32, [ctypes.c_int]),
}
