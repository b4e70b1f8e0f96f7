"""Helpers of the end-to-end tests (imported by name: a module called `conftest` is ambiguous
when several test folders have one). End-to-end tests run against the emulator: `pdfs emulate` runs as its own process (the real
firmware library, the real plant, a real pty), and the tests use the real `pdfs` commands
(in process through `pdfs_host.cli.main`, or as subprocesses where a process must die).

Every emulator gets its own flash file, status file and TX capture in the test's tmp dir.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path


REPO = Path(__file__).resolve().parents[2]


_FW_LIB: Path | None = None     # the session's copy of libpdfs_fw.so (see firmware_built)


def _env() -> dict:
    env = dict(os.environ)
    if _FW_LIB is not None:
        env["PDFS_FW_LIB"] = str(_FW_LIB)
    extra = [str(REPO / d) for d in ("core", "plant", "host", "training")]
    env["PYTHONPATH"] = os.pathsep.join(extra + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


class EmulatorProcess:
    """`pdfs emulate` in a subprocess, with its port, status file and TX capture."""

    def __init__(self, tmp: Path, *, faults: str = "", seed: int = 0, flash: Path | None = None,
                 extra: tuple[str, ...] = ()) -> None:
        self.dir = tmp
        tmp.mkdir(parents=True, exist_ok=True)
        self.port_file = tmp / "emu.port"
        self.status_file = tmp / "emu.status.json"
        self.capture = tmp / "emu.tx.bin"
        self.flash = flash or tmp / "flash.bin"
        self.stderr_path = tmp / "emu.stderr"
        cmd = [sys.executable, "-m", "pdfs_host", "emulate", "--port-file", str(self.port_file),
               "--status", str(self.status_file), "--tx-capture", str(self.capture),
               "--flash", str(self.flash), "--seed", str(seed), *extra]
        if faults:
            cmd += ["--faults", faults]
        self.cmd = cmd
        self._stderr = open(self.stderr_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._stderr, env=_env(), text=True)
        deadline = time.monotonic() + 60
        while not self.port_file.exists():
            if self.proc.poll() is not None:
                raise RuntimeError(f"pdfs emulate exited {self.proc.returncode}: {self.stderr()}")
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"pdfs emulate did not start in 60 s: {self.stderr()}")
            time.sleep(0.05)
        self.port = self.port_file.read_text().strip()
        self.stdout_first = self.proc.stdout.readline().strip()

    def status(self) -> dict:
        for _ in range(50):
            try:
                return json.loads(self.status_file.read_text())
            except (FileNotFoundError, ValueError):
                time.sleep(0.02)
        raise RuntimeError("no readable status file")

    def wait_status(self, pred, timeout: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout
        while True:
            st = self.status()
            if pred(st):
                return st
            if time.monotonic() > deadline:
                raise AssertionError(f"emulator status never satisfied the condition: {st}")
            time.sleep(0.1)

    def stderr(self) -> str:
        self._stderr.flush()
        return self.stderr_path.read_text()

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._stderr.close()
        return self.proc.returncode


def run_pdfs(argv: list[str], capsys) -> tuple[int, str, str]:
    """Runs `pdfs ARGV` in process; returns (exit status, stdout, stderr)."""
    from pdfs_host import cli

    capsys.readouterr()
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def pdfs_subprocess(argv: list[str], **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pdfs_host", *argv], env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def set_firmware_lib(path: Path) -> None:
    """The session's copy of libpdfs_fw.so, handed to every emulator subprocess."""
    global _FW_LIB
    _FW_LIB = path
