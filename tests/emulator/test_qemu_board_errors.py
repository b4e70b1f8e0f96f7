"""`pdfs emulate --qemu` refuses clearly, before anything starts: QEMU missing (what to
install), an ELF that is not a board build, options that belong to the HIL emulator only.
None of these needs QEMU itself."""

from __future__ import annotations

import struct

import pytest

from pdfs_host.cli import main
from pdfs_host.emulator import qemu_board
from pdfs_host.errors import PdfsError


def _elf(machine: int, vector: tuple[int, int] | None, cls: int = 1) -> bytes:
    """A minimal ELF header + one PT_LOAD at 0x08000000 holding (sp, reset)."""
    ehdr = bytearray(52)
    ehdr[:4] = b"\x7fELF"
    ehdr[4], ehdr[5] = cls, 1
    struct.pack_into("<HHI", ehdr, 16, 2, machine, 1)
    struct.pack_into("<III", ehdr, 24, 0x08000101, 52, 0)
    struct.pack_into("<HHHH", ehdr, 40, 52, 32, 1, 0)
    data = b"" if vector is None else struct.pack("<II", *vector)
    phdr = struct.pack("<IIIIIIII", 1, 84, 0x08000000, 0x08000000 if vector else 0x20000000, len(data), len(data), 5, 4)
    return bytes(ehdr) + phdr + data


def test_qemu_missing_names_the_package(monkeypatch):
    monkeypatch.setattr(qemu_board.shutil, "which", lambda name: None)
    with pytest.raises(PdfsError) as info:
        qemu_board.qemu_path()
    assert "qemu-system-arm is not installed" in info.value.message
    assert "apt-get install qemu-system-arm" in info.value.hint


def test_board_elf_checks(tmp_path):
    good = tmp_path / "good.elf"
    good.write_bytes(_elf(40, (0x20020000, 0x08000101)))
    assert qemu_board.check_board_elf(good)["initial_sp"] == 0x20020000
    cases = {
        "x86.elf": (_elf(62, (0x20020000, 0x08000101)), "ELF machine 62, not ARM"),
        "elf64.elf": (_elf(40, (0x20020000, 0x08000101), cls=2), "not a 32-bit little-endian ELF"),
        "novec.elf": (_elf(40, None), "no vector table at the flash base"),
        "badsp.elf": (_elf(40, (0x10000000, 0x08000101)), "do not fit the F411's flash and SRAM"),
        "text.elf": (b"not an elf at all", "is not an ELF file"),
    }
    for name, (data, words) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(PdfsError, match=words):
            qemu_board.check_board_elf(path)
    with pytest.raises(PdfsError, match="does not exist"):
        qemu_board.check_board_elf(tmp_path / "missing.elf")


def test_hil_only_options_are_refused_with_qemu(capsys, tmp_path):
    elf = tmp_path / "good.elf"
    elf.write_bytes(_elf(40, (0x20020000, 0x08000101)))
    rc = main(["emulate", "--qemu", "--elf", str(elf), "--flow", "lateral=0.2"])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and err == ("pdfs: error: --flow does not apply to --qemu (QEMU runs the board firmware alone: "
                               "no plant, tracker, flow or injected faults)")
    rc = main(["emulate", "--icount", "3"])
    assert rc != 0 and "--elf, --icount and --qemu-log need --qemu" in capsys.readouterr().err
