"""`pdfs info --port P [--json]`: the board's identity and health in one call.

HELLO -> INFO (protocol and firmware version, build id, policy, reset reason, uptime),
GET_HEALTH -> HEALTH (target board and MCU, the clock tree as it runs and whether it fell
back from the crystal, the CPU fault that caused the last reset), and the next TELEMETRY frame
(state, failsafe and sensor flags). `board_info(dev)` is the library function; a board whose
firmware predates HEALTH answers E_UNKNOWN_TYPE, and its report says so instead of failing.
"""

from __future__ import annotations

import json
import sys
import time

from pdfs_host import cli_options as opt

TELEMETRY_WAIT_S = 1.0


@opt.command("info", help="Ask the board (or the emulator, or the board ELF under QEMU) who it is and how it is: "
                          "protocol and firmware version, build id, target, policy hash and source, reset reason, "
                          "uptime, clock source, sensor status, failsafe state and the last fault record.")
@opt.port_option()
@opt.json_option("the report")
def command(**params) -> int:
    return run(opt.as_args(params))


def _hex(v: int) -> str:
    return f"0x{v:08X}"


def board_info(dev, telemetry_wait_s: float = TELEMETRY_WAIT_S) -> dict:
    """The report of a connected-or-not `Device` (connects if needed)."""
    from pdfs_host.device import DeviceNack
    from pdfs_host.protocol import codes
    from pdfs_host.protocol import messages as m

    info = dev.info if getattr(dev, "info", None) is not None else dev.connect()
    doc: dict = {
        "port": dev.port,
        "proto_version": info.proto_version,
        "fw_version": info.fw_version,
        "build_id": info.build_id,
        "spec_id": info.spec_id,
        "emulator": info.is_emulator,
        "reset_reason": codes.enum_name(codes.ResetReason, info.reset_reason).lower(),
        "reset_reason_code": info.reset_reason,
        "state": codes.enum_name(codes.State, info.state).lower(),
        "uptime_ms": info.uptime_ms,
        "policy": {
            "hash": info.policy_hash.hex(),
            "crc32": _hex(info.policy_crc32),
            "source": codes.enum_name(codes.PolicySource, info.policy_source).lower(),
            "dims": list(info.dims[: info.n_layers + 1]),
        },
        "baud": info.baud,
        "telemetry_hz": info.telemetry_hz,
    }
    try:
        h = dev.request(m.GetHealth())
    except DeviceNack as exc:
        if exc.code != codes.ErrorCode.E_UNKNOWN_TYPE:
            raise
        doc["health"] = None
        doc["health_note"] = "the firmware predates GET_HEALTH (no target, clock or fault record)"
    else:
        assert isinstance(h, m.Health)
        doc["target"] = {"board": h.target, "mcu": h.mcu}
        doc["clock"] = {
            "source": codes.enum_name(codes.ClockSource, h.clock_source).lower(),
            "hse_failed": h.hse_failed, "pll_failed": h.pll_failed,
            "sysclk_hz": h.sysclk_hz, "hclk_hz": h.hclk_hz, "pclk1_hz": h.pclk1_hz, "pclk2_hz": h.pclk2_hz,
        }
        last = None
        if h.fault_exception:
            last = {
                "exception": codes.enum_name(codes.FaultException, h.fault_exception).lower(),
                "pc": _hex(h.fault_pc), "lr": _hex(h.fault_lr), "psr": _hex(h.fault_psr),
                "cfsr": _hex(h.fault_cfsr), "hfsr": _hex(h.fault_hfsr),
                "mmfar": _hex(h.fault_mmfar), "bfar": _hex(h.fault_bfar), "uptime_ms": h.fault_uptime_ms,
            }
        doc["faults_since_power_on"] = h.fault_count
        doc["last_fault"] = last
    doc["telemetry"] = _telemetry(dev, telemetry_wait_s)
    return doc


def _telemetry(dev, wait_s: float) -> dict | None:
    from pdfs_host.protocol import codes

    before = dev.stats.telemetry
    deadline = time.monotonic() + wait_s
    while dev.stats.telemetry == before and time.monotonic() < deadline:
        time.sleep(0.01)
    tel = dev.last_telemetry
    if tel is None or dev.stats.telemetry == before:
        return None
    F = codes.Flag
    return {
        "state": codes.enum_name(codes.State, tel.state).lower(),
        "flags": tel.flags,
        "imu_fault": bool(tel.flags & F.IMU_FAULT),
        "power_fault": bool(tel.flags & F.POWER_FAULT),
        "host_timeout": bool(tel.flags & F.HOST_TIMEOUT),
        "stale_fix": bool(tel.flags & F.STALE_FIX),
        "trial": bool(tel.flags & F.TRIAL),
        "ramp_down": bool(tel.flags & F.RAMP_DOWN),
        "watchdog_reset": bool(tel.flags & F.WDT_RESET),
    }


def format_info(doc: dict) -> str:
    lines = [
        f"port            {doc['port']}",
        f"firmware        {doc['fw_version']} (build {doc['build_id']}), protocol v{doc['proto_version']}, spec {doc['spec_id']}",
    ]
    if doc.get("target"):
        lines.append(f"target          {doc['target']['board']} ({doc['target']['mcu']})")
    pol = doc["policy"]
    lines.append(f"policy          {pol['hash']} ({pol['source']}, crc {pol['crc32']}, dims {pol['dims']})")
    lines.append(f"reset reason    {doc['reset_reason']}; uptime {doc['uptime_ms'] / 1000:.1f} s; state {doc['state']}")
    if doc.get("clock"):
        c = doc["clock"]
        fb = ", fell back from the crystal" if c["hse_failed"] else ""
        fb += ", PLL did not lock" if c["pll_failed"] else ""
        lines.append(f"clock           {c['source']} {c['sysclk_hz'] / 1e6:g} MHz (APB1 {c['pclk1_hz'] / 1e6:g}, "
                     f"APB2 {c['pclk2_hz'] / 1e6:g} MHz{fb})")
    elif doc.get("health_note"):
        lines.append(f"health          {doc['health_note']}")
    tel = doc.get("telemetry")
    if tel is None:
        lines.append("sensors         no telemetry within the wait")
    else:
        sens = ", ".join(f"{n} {'FAULT' if tel[k] else 'ok'}" for n, k in (("imu", "imu_fault"), ("power", "power_fault")))
        fs = [n for n, k in (("host timeout", "host_timeout"), ("stale fix", "stale_fix"), ("ramp-down", "ramp_down")) if tel[k]]
        lines.append(f"sensors         {sens}")
        lines.append(f"failsafe        {', '.join(fs) if fs else 'none active'}")
    if "last_fault" in doc:
        lf = doc["last_fault"]
        if lf is None:
            lines.append(f"last fault      none at the last reset ({doc['faults_since_power_on']} since power-on)")
        else:
            lines.append(f"last fault      {lf['exception']} at pc {lf['pc']} (lr {lf['lr']}, cfsr {lf['cfsr']}, "
                         f"hfsr {lf['hfsr']}), {doc['faults_since_power_on']} since power-on")
    return "\n".join(lines)


def run(args) -> int:
    from pdfs_host.device import Device

    with Device.open(args.port) as dev:
        doc = board_info(dev)
    if args.json:
        print(json.dumps(doc, indent=2, sort_keys=True))
    else:
        print(format_info(doc))
    sys.stdout.flush()
    return 0
