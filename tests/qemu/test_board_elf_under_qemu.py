"""The exact board firmware (the ELF `pio run -e blackpill_f411ce` builds, unchanged) under
QEMU's netduinoplus2 (STM32F405: the F411's core and addresses), over the same protocol and
the same `pdfs` commands as a real board (docs/firmware.md, "The board binary under QEMU").

QEMU models USART1 and the timers but no RCC, I2C, PWM or flash writes, so this is what the
board binary does with no crystal (RCC reads 0: the HSI fallback), no sensors, and no way to
store a policy. The deliberate faults use the test build (env blackpill_f411ce_faulttest,
with the DEBUG_FAULT command). Skipped, with the reason, only where qemu-system-arm cannot be
had; scripts/setup.sh installs it.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from pdfs_host.device import Device, DeviceNack
from pdfs_host.emulator import qemu_board
from pdfs_host.emulator.pty_port import TcpPort
from pdfs_host.errors import PdfsError
from pdfs_host.protocol import PROTOCOL_VERSION, codes
from pdfs_host.protocol import messages as m

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("qemu-system-arm") is None,
                       reason="qemu-system-arm is not installed (scripts/setup.sh installs it: apt-get install qemu-system-arm)"),
]

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def board_elf(tmp_path_factory) -> Path:
    """The board build, copied so that a rebuild in the tree meanwhile changes nothing."""
    elf = qemu_board.build_elf()
    copy = tmp_path_factory.mktemp("elf") / "firmware.elf"
    shutil.copy2(elf, copy)
    return copy


@pytest.fixture(scope="session")
def faulttest_elf(tmp_path_factory) -> Path:
    elf = qemu_board.build_elf(env_name="blackpill_f411ce_faulttest")
    copy = tmp_path_factory.mktemp("elf_faulttest") / "firmware.elf"
    shutil.copy2(elf, copy)
    return copy


@contextmanager
def qemu(elf: Path):
    """(Device on the board's UART, the events it sent, the QemuBoard)."""
    board = qemu_board.QemuBoard(elf)
    tcp = TcpPort(0)
    stop = threading.Event()
    errors: list[BaseException] = []

    def pump():
        try:
            qemu_board.bridge(board, [tcp], stop.is_set)
        except BaseException as exc:  # reported by the test
            errors.append(exc)

    # the host is attached before the bridge moves the first byte: the boot's own frames
    # (BOOT, SENSOR_FAULT) wait in QEMU's socket until then, so none is lost to timing
    dev = Device.open(tcp.url)
    events: list[m.Event] = []
    dev.add_listener(lambda msg, seq, t: events.append(msg) if isinstance(msg, m.Event) else None)
    th = threading.Thread(target=pump, daemon=True)
    th.start()
    try:
        yield dev, events, board
    finally:
        dev.close()
        stop.set()
        th.join(timeout=5)
        tcp.close()
        board.close()
    assert not errors, errors


def _wait(pred, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


def _reconnect(dev: Device) -> m.Info:
    dev.info = None
    return dev.connect(attempts=15, timeout=0.4)


def test_boot_sends_boot_event_and_info(board_elf):
    t0 = time.monotonic()
    with qemu(board_elf) as (dev, events, board):
        info = dev.connect()
        first_frame_s = time.monotonic() - t0
        assert _wait(lambda: any(e.code == codes.EventCode.BOOT for e in events))
        boot = next(e for e in events if e.code == codes.EventCode.BOOT)
        # RCC_CSR reads 0 under QEMU: no reset flag, reported as unknown, never guessed
        assert boot.value == codes.ResetReason.UNKNOWN == info.reset_reason
        assert info.proto_version == PROTOCOL_VERSION and info.spec_id == "obs_v1" and not info.is_emulator
    assert first_frame_s < 10.0, f"first INFO after {first_frame_s:.2f} s"


def test_pdfs_info_matches_the_elf(board_elf, tmp_path):
    """`pdfs emulate --qemu` + `pdfs info --json` end to end, as a user runs them."""
    port_file = tmp_path / "port"
    emu = subprocess.Popen([sys.executable, "-m", "pdfs_host", "emulate", "--qemu", "--elf", str(board_elf),
                            "--port-file", str(port_file), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    try:
        assert _wait(port_file.exists, 20), emu.stderr.read() if emu.poll() is not None else "no port file"
        port = port_file.read_text().strip()
        r = subprocess.run([sys.executable, "-m", "pdfs_host", "info", "--port", port, "--json"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        doc = json.loads(r.stdout)
    finally:
        emu.terminate()
        emu.wait(timeout=10)
    version_h = (REPO / "firmware/include/pdfs/version.h").read_text()
    ver = ".".join(re.search(rf"#define PDFS_FW_{k} (\d+)", version_h).group(1) for k in ("MAJOR", "MINOR", "PATCH"))
    assert doc["fw_version"] == ver
    assert doc["build_id"].encode() + b"\0" in board_elf.read_bytes()  # the id compiled into this ELF
    assert doc["target"] == {"board": "blackpill_f411ce", "mcu": "STM32F411CE"}
    assert doc["reset_reason"] == "unknown" and doc["last_fault"] is None
    for key in ("proto_version", "uptime_ms", "policy", "clock", "telemetry", "faults_since_power_on"):
        assert key in doc
    assert doc["telemetry"]["imu_fault"] and doc["telemetry"]["power_fault"]


def test_ping_and_parameter_round_trip(board_elf):
    with qemu(board_elf) as (dev, events, board):
        dev.connect()
        assert isinstance(dev.request(m.Ping()), m.Ack)
        pid = next(d.id for d in codes.PARAMS.values() if d.name == "servo_rate_hz")
        before = dev.request(m.ParamGet(id=pid))
        assert isinstance(before, m.ParamValue)
        new = 100.0 if before.value != 100.0 else 150.0
        applied = dev.request(m.ParamSet(id=pid, value=new))  # answered with the value applied
        assert isinstance(applied, m.ParamValue) and applied.value == new
        after = dev.request(m.ParamGet(id=pid))
        assert after.value == new and after.min == before.min and after.max == before.max
        with pytest.raises(DeviceNack) as info:
            dev.request(m.ParamSet(id=pid, value=before.max + 1.0))
        assert info.value.code == codes.ErrorCode.E_RANGE


def test_reboot_is_a_real_restart_reported_as_software(board_elf):
    with qemu(board_elf) as (dev, events, board):
        first = dev.connect()
        assert first.reset_reason == codes.ResetReason.UNKNOWN
        assert isinstance(dev.request(m.Reboot()), m.Ack)
        assert _wait(lambda: sum(e.code == codes.EventCode.BOOT for e in events) >= 2)
        info = _reconnect(dev)
        # RCC_CSR reads 0 here too: the firmware's own mark in .noinit says it asked for it
        assert info.reset_reason == codes.ResetReason.SOFTWARE
        assert [e.value for e in events if e.code == codes.EventCode.BOOT][-1] == codes.ResetReason.SOFTWARE
        assert dev.stats.resets >= 1


def test_missing_sensors_are_reported_and_the_trial_is_refused_naming_them(board_elf, tmp_path):
    """No I2C under QEMU: both sensors fault at boot (SENSOR_FAULT events, telemetry flags,
    fault state), and `pdfs trial` stops with one line naming them (a fake tracker plays
    the tank, so that the trial gets as far as START_TRIAL)."""
    with qemu(board_elf) as (dev, events, board):
        info = dev.connect()
        assert info.state == codes.State.FAULT
        assert _wait(lambda: {e.value for e in events if e.code == codes.EventCode.SENSOR_FAULT} == {0, 1})
        assert _wait(lambda: dev.last_telemetry is not None)
        assert dev.last_telemetry.flags & codes.Flag.IMU_FAULT and dev.last_telemetry.flags & codes.Flag.POWER_FAULT
    port_file = tmp_path / "port"
    emu = subprocess.Popen([sys.executable, "-m", "pdfs_host", "emulate", "--qemu", "--elf", str(board_elf),
                            "--port-file", str(port_file), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    tracker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        udp_port = probe.getsockname()[1]
    stop = threading.Event()

    def send_fixes():
        t0 = time.monotonic()
        while not stop.is_set():
            tracker.sendto(f"{time.monotonic() - t0:.3f} 0.0 0.0 0.0\n".encode(), ("127.0.0.1", udp_port))
            time.sleep(0.02)

    th = threading.Thread(target=send_fixes, daemon=True)
    try:
        assert _wait(port_file.exists, 20)
        th.start()
        r = subprocess.run([sys.executable, "-m", "pdfs_host", "trial", "--port", port_file.read_text().strip(),
                            "--log", str(tmp_path / "t.csv"), "--target", "1.0", "--horizon", "3",
                            "--tracker", f"udp://127.0.0.1:{udp_port}"], capture_output=True, text=True, timeout=120)
    finally:
        stop.set()
        tracker.close()
        emu.terminate()
        emu.wait(timeout=10)
    lines = r.stderr.strip().splitlines()
    assert r.returncode != 0 and len(lines) == 1, r.stderr
    assert "refused START_TRIAL" in lines[0] and "the IMU (MPU-6050) and the power sensor (INA219) do not answer" in lines[0]


def test_garbage_on_the_link_then_a_good_handshake(board_elf):
    with qemu(board_elf) as (dev, events, board):
        dev.connect()
        junk = bytes((i * 37 + 11) & 0xFF or 1 for i in range(3000))  # no delimiter inside
        dev.transport.write(junk)
        dev.transport.write(bytes(range(256)) * 4)  # delimiters and every byte value
        time.sleep(0.3)
        info = _reconnect(dev)
        assert info.spec_id == "obs_v1"
        assert isinstance(dev.request(m.Ping()), m.Ack)


def test_the_hsi_fallback_keeps_the_link_and_is_reported(board_elf):
    """QEMU's RCC never reports the crystal or the PLL ready: the firmware falls back to
    the 16 MHz HSI, computes every peripheral clock from the tree it reads back (so the baud
    divisor is 16 MHz / 115200 on silicon), keeps working, and says so in HEALTH."""
    with qemu(board_elf) as (dev, events, board):
        dev.connect()
        h = dev.request(m.GetHealth())
        assert isinstance(h, m.Health)
        assert h.clock_source == codes.ClockSource.HSI and h.hse_failed and h.pll_failed
        assert h.sysclk_hz == h.hclk_hz == h.pclk1_hz == h.pclk2_hz == 16_000_000
        for _ in range(20):
            assert isinstance(dev.request(m.Ping()), m.Ack)
        assert _wait(lambda: dev.stats.telemetry >= 5)  # the timers run from the same tree


@pytest.mark.parametrize("kind,exception,cfsr_bit", [(1, codes.FaultException.BUSFAULT, 1 << 9),
                                                      (2, codes.FaultException.USAGEFAULT, 1 << 16)])
def test_a_deliberate_fault_is_recorded_and_reported_after_the_reset(faulttest_elf, kind, exception, cfsr_bit):
    """DEBUG_FAULT (test build): 1 loads from 0xCCCCCCC0 (BusFault, PRECISERR with BFAR),
    2 runs an undefined instruction (UsageFault, UNDEFINSTR). The handler records the stacked
    PC and the fault registers in .noinit and resets; the board then reports reset reason 6,
    a FAULT event after BOOT, and the whole record in HEALTH (`pdfs info`)."""
    with qemu(faulttest_elf) as (dev, events, board):
        dev.connect()
        h0 = dev.request(m.GetHealth())
        assert h0.fault_exception == 0 and h0.fault_count == 0
        dev.send(m.DebugFault(kind=kind))
        assert _wait(lambda: any(e.code == codes.EventCode.FAULT for e in events), 10)
        info = _reconnect(dev)
        assert info.reset_reason == codes.ResetReason.FAULT
        assert [e.value for e in events if e.code == codes.EventCode.FAULT] == [exception]
        boots = [i for i, e in enumerate(events) if e.code == codes.EventCode.BOOT]
        fault_at = next(i for i, e in enumerate(events) if e.code == codes.EventCode.FAULT)
        assert boots[-1] < fault_at  # after the BOOT of the reset it caused
        h = dev.request(m.GetHealth())
        assert h.fault_exception == exception and h.fault_count == 1
        assert h.fault_cfsr & cfsr_bit
        assert 0x08000000 <= h.fault_pc < 0x08010000  # inside the image: the faulting instruction
        if kind == 1:
            assert h.fault_bfar == 0xCCCCCCC0
        from pdfs_host.commands.info import board_info, format_info

        text = format_info(board_info(dev, telemetry_wait_s=2.0))
        assert f"last fault      {exception.name.lower()} at pc 0x{h.fault_pc:08X}" in text


def test_not_a_board_elf_is_refused(tmp_path):
    host_elf = Path(sys.executable).resolve()
    with pytest.raises(PdfsError, match="not a 32-bit little-endian ELF|not ARM"):
        qemu_board.check_board_elf(host_elf)
    junk = tmp_path / "x.elf"
    junk.write_bytes(b"hello")
    with pytest.raises(PdfsError, match="is not an ELF file"):
        qemu_board.check_board_elf(junk)
    r = subprocess.run([sys.executable, "-m", "pdfs_host", "emulate", "--qemu", "--elf", str(junk)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and r.stderr.strip().startswith("pdfs: error:") and len(r.stderr.strip().splitlines()) == 1
