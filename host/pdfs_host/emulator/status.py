"""The emulator's status document (counts, times, regime, trial, faults, link figures) and its
file: `pdfs emulate --status FILE` rewrites it atomically (a temporary file, then a rename)
every STATUS_EVERY_S of wall time and at exit, so a reader never sees half a document.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from pdfs_host.emulator import firmware_lib as fwl

STATUS_EVERY_S = 0.5


def status_doc(emu) -> dict:
    """What a runner.Emulator reports of itself."""
    resets = {fwl.RESET_REASONS[r]: emu.fw.reset_count(r) for r in fwl.RESET_REASONS}
    tr = emu.monitor.trial
    wall = emu.wall_running_s
    pacer = emu.pacer
    v_s = emu.v_s
    link = emu.link_stats
    return {
        "pid": os.getpid(),
        **emu.status_info,
        "baud": emu.baud,
        "flash": None if emu.flash_path is None else str(emu.flash_path),
        "seed": emu.opt.seed,
        "faults_spec": emu.opt.faults.text,
        "flow": emu.opt.flow,
        "realtime": emu.opt.realtime,
        "regime": pacer.regime,
        "chunk_ms": emu.chunk_us / 1000,
        "lookahead_s": emu.opt.lookahead_s,
        "virtual_s": round(v_s, 6),
        "wall_s": round(wall, 3),
        "x_realtime": round(v_s / wall, 3) if wall > 0 else None,
        "paced_wall_s": round(emu.paced_wall_s, 3),
        "backpressure_wall_s": round(emu.backpressure_wall_s, 3),
        "busy_wall_s": round(emu.busy_wall_s, 3),
        "realtime_slips": pacer.realtime_slips,
        "trial": {"running": tr.running, "mode": tr.mode, "start_virtual_s": tr.start_v_s,
                  "started": tr.started, "ended": tr.ended, "last_end_reason": tr.last_end_reason},
        "faults": emu.counts.as_dict(),
        "link": {**link,
                 "tx_bytes_per_virtual_s": round(link["board_tx_bytes"] / v_s, 2) if v_s > 0 else None,
                 "board_frames": emu.monitor.stats.tx_frames,
                 "telemetry_frames": emu.monitor.stats.telemetry_frames,
                 "host_frames": emu.monitor.stats.rx_frames,
                 "rx_pending": emu.rx_pending_bytes,
                 "port_written_bytes": emu.port_written_bytes(),
                 "last_host_rx_virtual_s": round(pacer.last_rx_us * 1e-6, 6) if pacer.last_rx_us >= 0 else None},
        "tracker": None if emu.tracker is None else {"url": emu.tracker.url, "fixes_sent": emu.tracker.sent,
                                                     "send_errors": emu.tracker.send_errors,
                                                     "relay_lag": emu.monitor.relay_lag_summary()},
        "trial_truth": emu.trial_truth,
        "resets": resets,
        "boots_seen": emu.monitor.stats.boots,
        "plant": emu.plant.truth(),
    }


def write_status_file(path: Path, doc: dict) -> None:
    """`doc` as JSON at `path`, replaced atomically."""
    tmp = Path(f"{path}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, path)
