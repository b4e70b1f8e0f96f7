"""The emulator's pacing regimes (runner.py docstring): real time; fast while the host
talks; back to real time once the host has been quiet for the lookahead. These check the
regime: the bound each one puts on virtual time (never ahead of the wall clock where it is
paced), with wide margins below, since a loaded machine may starve the loop; the machine's
speed is bench/emulator_speed.py's business."""

from __future__ import annotations

import threading
import time

import pytest
import serial

from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.pty_port import PtyPort
from pdfs_host.emulator.runner import Emulator, EmulatorOptions
from pdfs_host.protocol import Ping

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def library():
    return fwl.locate_library(quiet=False)


def _run_for_wall(emu: Emulator, seconds: float) -> float:
    v0 = emu.v_s
    end = time.monotonic() + seconds
    emu.run(lambda: time.monotonic() >= end)
    return emu.v_s - v0


def test_realtime_follows_the_wall_clock(library):
    emu = Emulator(EmulatorOptions(realtime=True, volatile_flash=True, library=library))
    dv = _run_for_wall(emu, 1.0)
    assert 0.5 <= dv <= 1.02 and emu.regime == "realtime"


def test_a_quiet_host_gets_real_time_after_the_lookahead(library):
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library, lookahead_s=0.25))
    emu.feed_host_bytes(b"\x00")                   # the host's last byte, at virtual 0
    dv = _run_for_wall(emu, 1.0)
    # 0.25 s run ahead (fast), then paced: at most 0.25 + 1.0 s of virtual time
    assert 0.6 <= dv <= 1.27 and emu.regime == "paced"


def test_a_talking_host_gets_fast_virtual_time(library):
    emu = Emulator(EmulatorOptions(volatile_flash=True, library=library, lookahead_s=0.25))
    pty = PtyPort()
    emu.attach_port(pty)
    stop = threading.Event()

    def host():
        with serial.Serial(pty.path, 115200, timeout=0) as s:
            seq = 0
            while not stop.is_set():
                s.write(Ping().encode(seq))
                seq = (seq + 1) % 256
                s.read(65536)                       # keeps up with the board's output
                time.sleep(0.002)

    t = threading.Thread(target=host)
    t.start()
    try:
        dv = _run_for_wall(emu, 1.5)
    finally:
        stop.set()
        t.join()
        emu.close()
    assert dv > 2.5                                 # clearly faster than real time
    assert emu.link_stats["host_rx_bytes"] > 0 and emu.paced_wall_s < 0.5
