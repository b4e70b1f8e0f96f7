"""The same shared exchanges against the board build itself (firmware.elf of
`pio run -e blackpill_f411ce`) under QEMU's netduinoplus2 (an STM32F405: the F411's core,
USART1 and flash layout; /work/shared/notes/qemu-board.md). QEMU models no I2C and no flash
writes, so the exchanges that start a trial (E_SENSOR there) or store a policy are left to the
emulator; the rest (versions, order of checks, NACK details, retries of SET_GAIT and STOP,
POS_FIX, rounding, upload rules) must give the same answers on the board build.

The board HAL starts its TX by pending the USART1 interrupt (QEMU's USART never raises TXE), so
the unchanged ELF answers on its own; waits are in wall time (QEMU's timers do not keep the
programmed rate). The ELF is built (incrementally) first; skipped only without
qemu-system-arm. tests/qemu checks the board build's own behaviour under QEMU (boot, HEALTH,
reset reasons, faults)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from test_protocol_rules import VECTORS, _check
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.framing import PROTOCOL_VERSION, FrameDecoder
from wire import Wire

ROOT = Path(__file__).resolve().parents[2]
NEEDS_SENSORS_OR_FLASH = (m.StartTrial.TYPE,)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def qemu_board():
    if shutil.which("qemu-system-arm") is None:
        pytest.skip("qemu-system-arm is not installed (scripts/setup.sh installs it)")
    from pdfs_host.emulator.qemu_board import build_elf

    elf = build_elf()  # `pio run -e blackpill_f411ce`: incremental, so the ELF matches the sources
    proc = subprocess.Popen(["qemu-system-arm", "-M", "netduinoplus2", "-kernel", str(elf), "-nographic",
                             "-monitor", "none", "-serial", "pty"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        found = re.search(r"(/dev/pts/\d+)", line)
        assert found, f"qemu did not offer a pty: {line!r}"
        wire = Wire(found.group(1), wall_scale=10.0)  # QEMU's timers run about 10x slow
        try:
            wire.handshake()  # bytes sent before the guest's USART is up are lost
            yield wire
        finally:
            wire.close()
    finally:
        proc.kill()
        proc.wait()


def _runs_on_qemu(ex) -> bool:
    return all(FrameDecoder().feed(bytes.fromhex(st["send_hex"]))[0].type not in NEEDS_SENSORS_OR_FLASH
               for st in ex["steps"])


def test_board_build_speaks_protocol_2_under_qemu(qemu_board):
    info = qemu_board.info()
    assert info.proto_version == PROTOCOL_VERSION and info.build_id == "dev" and info.spec_id == "obs_v1"


@pytest.mark.parametrize("ex", [ex for ex in VECTORS["exchanges"] if _runs_on_qemu(ex)],
                         ids=lambda ex: f"{ex['section']}: {ex['name']}")
def test_exchange_on_the_board_build(qemu_board, ex):
    # no REBOOT between exchanges (QEMU's system reset does not bring the guest's timers back):
    # the board is idle after each of them; 4 STOPs with fresh seqs flush its retry memory
    for _ in range(4):
        _, r = qemu_board.command(m.Stop(reason=0), wait_s=0.3)
        assert isinstance(r, m.Ack)
    for i, step in enumerate(ex["steps"]):
        wire = bytes.fromhex(step["send_hex"])
        (frame,) = FrameDecoder().feed(wire)
        mark = qemu_board.send(wire)
        _check(i, qemu_board.reply(frame.type, frame.seq, mark,
                                   board_s=0.1 if step["expect"]["type"] == "none" else 0.3),
               step["expect"])
