"""`pdfs ports`: list candidate serial ports (with USB VID:PID) and running emulators."""

from __future__ import annotations

import json
from pathlib import Path

from pdfs_host import cli_options as opt
from pdfs_host.console import note


@opt.command("ports", help="List candidate serial ports with their USB VID:PID, and the ports of running "
                           "`pdfs emulate` instances (ptys are not listed by the OS).")
def command(**params) -> int:
    return run(opt.as_args(params))


def list_ports() -> list[dict]:
    from serial.tools import list_ports as lp

    out = []
    for p in sorted(lp.comports(), key=lambda p: p.device):
        vidpid = f"{p.vid:04X}:{p.pid:04X}" if p.vid is not None and p.pid is not None else None
        out.append({"port": p.device, "vid_pid": vidpid, "description": p.description or "",
                    "serial_number": p.serial_number, "kind": "usb" if vidpid else "serial"})
    return out


def list_emulators() -> list[dict]:
    from pdfs_host import emulator_registry

    d = emulator_registry.registry_dir()
    out = []
    if d.is_dir():
        for f in sorted(d.glob("*.json")):
            try:
                doc = json.loads(Path(f).read_text())
            except (ValueError, OSError):
                continue
            if not isinstance(doc, dict) or "port" not in doc:
                continue
            if emulator_registry.lookup(doc["port"]) is None:
                continue  # stale: its process is gone
            what = doc.get("kind") or "pdfs emulator"
            tracker = f"tracker {doc['tracker']}" if doc.get("tracker") else "no tracker"
            out.append({"port": doc["port"], "vid_pid": None, "description": f"{what} (pid {doc.get('pid')}), {tracker}",
                        "serial_number": None, "kind": "emulator"})
    return out


def run(args) -> int:
    rows = list_ports() + list_emulators()
    if not rows:
        note("no serial ports found (a board shows up as /dev/ttyACM* or /dev/ttyUSB*; `pdfs emulate` prints "
             "the emulator's port)", who=None)
        return 0
    for r in rows:
        print(f"{r['port']}\t{r['vid_pid'] or '-'}\t{r['description']}")
    return 0
