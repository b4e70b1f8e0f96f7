"""The timed faults of `--faults` (faults.py) applied to the running board: each chunk, the
events whose trial time has come fire on the firmware library (device NACK or hang, reset,
brown-out, HardFault, main-loop stall) or on the link (stall), and devices whose fault
duration is over answer again. The byte faults of the link live in faults.LinkFaults; this
module owns the one instance, the timed schedule and the counts of both.
"""

from __future__ import annotations

from typing import Callable

from pdfs_host.emulator import firmware_lib as fwl
from pdfs_host.emulator.faults import FaultCounts, FaultSpec, LinkFaults, TimedFaults

SIM_FAULT_PC = 0x0800_0000  # the simulation has no program counter to record: the flash base stands in


class FaultInjector:
    """`event(text)` reports each fault; `board_reset()` is called after every reset the
    injector causes (the link monitor must forget the conversation)."""

    def __init__(self, spec: FaultSpec, seed: int, fw: fwl.FirmwareLib, event: Callable[[str], None],
                 board_reset: Callable[[], None]) -> None:
        self.fw, self._event, self._board_reset = fw, event, board_reset
        self.counts = FaultCounts()
        self.link = LinkFaults(spec, seed, self.counts)
        self.timed = TimedFaults(spec)
        self._stall_until_us: int | None = None

    def tick(self, v_us: int, trial_time: float | None, held_rx: int) -> None:
        """At the start of a chunk at virtual time v_us (`held_rx`: host bytes held back by a
        link stall, for the message when it ends)."""
        if trial_time is not None:
            for fault in self.timed.due(trial_time):
                self._fire(fault, v_us, trial_time)
        for kind in self.timed.restores(v_us * 1e-6):
            self._restore(kind)
        if self._stall_until_us is not None and v_us >= self._stall_until_us:
            self._stall_until_us = None
            self.link.stalled = False
            self._event(f"fault: link stall over ({held_rx} held host bytes follow)")

    def _fire(self, fault, v_us: int, tt: float) -> None:
        kind, dur = fault.kind, fault.duration
        v_s = v_us * 1e-6
        self.counts.events.append((round(v_s, 6), round(tt, 6), kind, dur))
        if kind == "stall":
            self.link.stalled = True
            self._stall_until_us = v_us + round(dur * 1e6)
            self.counts.stalls += 1
            self._event(f"fault: link stall for {dur:g} s")
        elif kind in ("imu_fail", "imu_hang", "power_fail", "power_hang"):
            dev = fwl.DEV_IMU if kind.startswith("imu") else fwl.DEV_POWER
            mode = fwl.FAULT_NACK if kind.endswith("fail") else fwl.FAULT_HANG
            self.fw.fault_device(dev, mode)
            self.counts.device_faults += 1
            name = "MPU-6050" if dev == fwl.DEV_IMU else "power sensor"
            how = "stops answering (NACK)" if mode == fwl.FAULT_NACK else "holds the bus"
            self._event(f"fault: {name} {how}" + ("" if dur is None else f" for {dur:g} s"))
            if dur is not None:
                self.timed.schedule_restore(v_s + dur, "imu" if dev == fwl.DEV_IMU else "power")
        elif kind in ("reset", "brownout"):
            reason = 3 if kind == "reset" else 4
            self.fw.reset(reason)
            self.counts.resets += 1
            self._board_reset()
            self._event(f"fault: board reset (reason {reason}, {fwl.RESET_REASONS[reason]})")
        elif kind == "cpu_fault":
            self.fw.cpu_fault(3, SIM_FAULT_PC)
            self.counts.resets += 1
            self._board_reset()
            self._event("fault: the firmware takes a HardFault (recorded, board reset with reason 6)")
        elif kind == "fw_stall":
            self.fw.stall_ms(round(dur * 1000))
            self.counts.fw_stalls += 1
            self._event(f"fault: firmware main loop stalls for {dur:g} s")

    def _restore(self, kind: str) -> None:
        dev = fwl.DEV_IMU if kind == "imu" else fwl.DEV_POWER
        self.fw.fault_device(dev, fwl.FAULT_NONE)
        self.counts.device_restores += 1
        self._event(f"fault over: {'MPU-6050' if kind == 'imu' else 'power sensor'} answers again")
