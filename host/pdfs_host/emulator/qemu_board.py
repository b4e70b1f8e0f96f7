"""The exact board firmware (`pio run -e blackpill_f411ce`'s firmware.elf) under QEMU, behind
the same kind of port as the HIL emulator (`pdfs emulate --qemu`).

QEMU 7.2's `netduinoplus2` is an STM32F405: the F411's Cortex-M4F core, flash layout and the
addresses of USART1, TIM2-5, RCC and I2C1 (shared/notes/qemu-board.md; docs/firmware.md,
"The board binary under QEMU", lists what it models and what it does not). Its USART1 is
served by QEMU on a loopback TCP socket; `QemuBoard` connects to it as the only client and
the bridge copies bytes both ways between it and the ports `pdfs` opens: a raw pty
(`PtyPort`, the same class the HIL emulator uses) and optionally a TCP listener. The ELF is
checked first (32-bit ARM, vector table at the flash base 0x08000000, entry inside the
image), so a host build or another board's ELF is refused with a clear error.

`-icount shift=N,sleep=off` (`icount=N`) makes instruction timing repeatable; without it the
guest runs as fast as QEMU's TCG allows. QEMU's timer model does not keep the programmed
periods (about 10x slow for the 10 ms timer), so telemetry and trials run slow in guest
time; the protocol does not depend on it.
"""

from __future__ import annotations

import os
import select
import shutil
import socket
import struct
import subprocess
import time
from pathlib import Path

from pdfs_host.console import note
from pdfs_host.errors import PdfsError

QEMU = "qemu-system-arm"
MACHINE = "netduinoplus2"
BOARD_ENV = "blackpill_f411ce"
FLASH_BASE = 0x08000000
IMAGE_SIZE = 64 * 1024           # stm32f411.ld: sectors 0-3
EM_ARM = 40
CONNECT_TIMEOUT_S = 10.0


def default_elf(root: Path | None = None, env_name: str = BOARD_ENV) -> Path:
    from pdfs_host.emulator.firmware_lib import repo_root

    return (root or repo_root()) / ".pio" / "build" / env_name / "firmware.elf"


def build_elf(root: Path | None = None, quiet: bool = True, env_name: str = BOARD_ENV) -> Path:
    """`pio run -e ENV` (the board build by default; blackpill_f411ce_faulttest for the tests),
    returning its firmware.elf."""
    from pdfs_host.emulator.firmware_lib import _pio_command, repo_root

    root = root or repo_root()
    cmd = _pio_command() + ["run", "-e", env_name]
    env = dict(os.environ)
    env.setdefault("PLATFORMIO_SETTING_ENABLE_TELEMETRY", "no")
    env.setdefault("PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL", "3650")
    if not quiet:
        note(f"building the board firmware: {' '.join(cmd)}")
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, env=env)
    elf = default_elf(root, env_name)
    if proc.returncode != 0 or not elf.is_file():
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise PdfsError(f"building the board firmware failed (`{' '.join(cmd)}` exit {proc.returncode}):\n{tail}",
                        hint=f"fix the build error above; `pio run -e {env_name}` reproduces it")
    return elf


def check_board_elf(path: Path) -> dict:
    """Refuses anything but a Cortex-M board image for this flash layout; returns
    {"entry", "vector_base", "initial_sp"} of the ELF."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise PdfsError(f"board firmware {path} does not exist",
                        hint="build it with `pio run -e blackpill_f411ce`, or pass --elf FILE") from None
    except OSError as exc:
        raise PdfsError(f"cannot read {path}: {exc.strerror}") from None
    if data[:4] != b"\x7fELF":
        raise PdfsError(f"{path} is not an ELF file", hint="pass the firmware.elf of `pio run -e blackpill_f411ce`")
    if data[4] != 1 or data[5] != 1:
        raise PdfsError(f"{path} is not a 32-bit little-endian ELF (a host build?)",
                        hint="pass the board build: .pio/build/blackpill_f411ce/firmware.elf")
    e_machine, = struct.unpack_from("<H", data, 18)
    if e_machine != EM_ARM:
        raise PdfsError(f"{path} is built for ELF machine {e_machine}, not ARM ({EM_ARM}): not a board build",
                        hint="pass the board build: .pio/build/blackpill_f411ce/firmware.elf")
    e_entry, e_phoff = struct.unpack_from("<II", data, 24)
    e_phentsize, e_phnum = struct.unpack_from("<HH", data, 42)
    vector = None
    for i in range(e_phnum):
        p_type, p_offset, _vaddr, p_paddr, p_filesz = struct.unpack_from("<IIIII", data, e_phoff + i * e_phentsize)
        if p_type == 1 and p_paddr == FLASH_BASE and p_filesz >= 8:
            vector = struct.unpack_from("<II", data, p_offset)
    if vector is None:
        raise PdfsError(f"{path} has no vector table at the flash base 0x{FLASH_BASE:08X}: not an STM32F411 board build",
                        hint="pass the board build: .pio/build/blackpill_f411ce/firmware.elf")
    sp, reset = vector
    if not FLASH_BASE <= (reset & ~1) < FLASH_BASE + IMAGE_SIZE or not 0x20000000 < sp <= 0x20000000 + 128 * 1024:
        raise PdfsError(f"{path}: reset vector 0x{reset:08X} / stack 0x{sp:08X} do not fit the F411's flash and SRAM",
                        hint="pass the board build: .pio/build/blackpill_f411ce/firmware.elf")
    return {"entry": e_entry, "vector_base": FLASH_BASE, "initial_sp": sp, "reset_vector": reset}


def qemu_path() -> str:
    path = shutil.which(QEMU)
    if path is None:
        raise PdfsError(f"{QEMU} is not installed (needed to run the board firmware under QEMU)",
                        hint="apt-get install qemu-system-arm (scripts/setup.sh installs it)")
    return path


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class QemuBoard:
    """A running qemu-system-arm with the board ELF; its USART1 as a byte stream."""

    def __init__(self, elf: Path, *, icount: int | None = None, log_path: Path | None = None,
                 extra_args: list[str] | None = None) -> None:
        self.elf = Path(elf)
        self.elf_info = check_board_elf(self.elf)
        exe = qemu_path()
        port = _free_port()
        self.cmd = [exe, "-M", MACHINE, "-kernel", str(self.elf), "-nographic", "-monitor", "none",
                    "-serial", f"tcp:127.0.0.1:{port},server=on,wait=on"]
        if icount is not None:
            self.cmd += ["-icount", f"shift={int(icount)},sleep=off"]
        self.cmd += list(extra_args or [])
        self._log = open(log_path, "wb") if log_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(self.cmd, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT)
        self.started = time.monotonic()
        self.sock = self._connect(port)
        self.bytes_from_board = 0
        self.bytes_to_board = 0

    def _connect(self, port: int) -> socket.socket:
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while True:
            if self.proc.poll() is not None:
                raise PdfsError(f"{QEMU} exited with status {self.proc.returncode} before serving the UART "
                                f"(`{' '.join(self.cmd)}`)", hint="run that command by hand to see QEMU's message")
            try:
                s = socket.create_connection(("127.0.0.1", port), timeout=0.5)
            except OSError:
                if time.monotonic() > deadline:
                    self.close()
                    raise PdfsError(f"{QEMU} did not open its UART socket within {CONNECT_TIMEOUT_S:g} s") from None
                time.sleep(0.05)
                continue
            s.setblocking(False)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return s

    def fileno(self) -> int:
        return self.sock.fileno()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def read(self, max_bytes: int = 65536) -> bytes:
        try:
            data = self.sock.recv(max_bytes)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            return b""
        self.bytes_from_board += len(data)
        return data

    def write(self, data: bytes) -> int:
        try:
            n = self.sock.send(data)
        except (BlockingIOError, InterruptedError):
            return 0
        self.bytes_to_board += n
        return n

    def close(self) -> None:
        try:
            if hasattr(self, "sock"):
                self.sock.close()
        except OSError:
            pass
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._log is not subprocess.DEVNULL:
            self._log.close()


def bridge(board: QemuBoard, ports: list, stop, poll_s: float = 0.05) -> None:
    """Copies bytes both ways between the board's UART and every port until stop() is true
    or QEMU exits (then PdfsError). A port that cannot take bytes now keeps them queued."""
    pending: dict[int, bytearray] = {id(p): bytearray() for p in ports}
    while not stop():
        if not board.alive():
            raise PdfsError(f"{QEMU} exited with status {board.proc.returncode}", hint="see the QEMU log (--qemu-log)")
        rfds = [board.fileno()]
        for p in ports:
            rfds.extend(p.filenos() if hasattr(p, "filenos") else [p.fileno()])
        try:
            select.select(rfds, [], [], poll_s)
        except InterruptedError:
            continue
        data = board.read()
        if data:
            for p in ports:
                pending[id(p)] += data
        for p in ports:
            buf = pending[id(p)]
            if buf:
                n = p.write(bytes(buf[:65536]))
                del buf[:n]
            incoming = p.read(4096)
            while incoming:
                sent = board.write(incoming)
                incoming = incoming[sent:]
                if incoming:
                    select.select([], [board.fileno()], [], poll_s)
