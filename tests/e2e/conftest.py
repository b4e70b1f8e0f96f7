"""Fixtures of the end-to-end tests against the emulator; the helpers they use live in
e2e_support.py (see there)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from e2e_support import EmulatorProcess, set_firmware_lib  # noqa: E402
from pdfs_host.emulator import firmware_lib  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="session")
def firmware_built(tmp_path_factory) -> Path:
    """Builds libpdfs_fw.so once (if stale) and gives every emulator of the session the same
    copy of it (PDFS_FW_LIB), so that a rebuild in the tree meanwhile changes nothing here."""
    import shutil

    lib = firmware_lib.locate_library(quiet=False)
    copy = tmp_path_factory.mktemp("fw") / lib.name
    shutil.copy2(lib, copy)
    set_firmware_lib(copy)
    return copy


@pytest.fixture
def start_emulator(tmp_path, firmware_built):
    started: list[EmulatorProcess] = []

    def start(name: str = "emu", **kw) -> EmulatorProcess:
        emu = EmulatorProcess(tmp_path / name, **kw)
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()
