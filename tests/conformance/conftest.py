"""Fixtures of the protocol conformance suite: one emulator (`pdfs emulate --realtime`, the
firmware's own C behind a pty) for the session, and a :class:`Wire` to it that sends raw
frames and collects everything the board sends (see wire.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "e2e"))

from e2e_support import EmulatorProcess, set_firmware_lib  # noqa: E402
from pdfs_host.emulator import firmware_lib  # noqa: E402
from wire import Wire  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="session")
def emulator(tmp_path_factory):
    import shutil

    lib = firmware_lib.locate_library(quiet=False)
    copy = tmp_path_factory.mktemp("fw") / lib.name
    shutil.copy2(lib, copy)
    set_firmware_lib(copy)
    emu = EmulatorProcess(tmp_path_factory.mktemp("conformance"), extra=("--realtime", "--volatile-flash"))
    yield emu
    emu.stop()


@pytest.fixture
def board(emulator):
    """The board, freshly rebooted (defaults, no trial, empty retry memory)."""
    w = Wire(emulator.port)
    try:
        w.handshake()
        w.reboot()
        yield w
    finally:
        w.close()
