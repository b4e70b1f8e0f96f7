"""The board ELF under QEMU: time from starting qemu-system-arm to the board's first frame,
and the round trip of a PING, medians of repeated runs (docs/firmware.md, "The board binary
under QEMU"). Builds the board ELF when missing.

    python bench/qemu_board.py [--runs N] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time


def measure(elf, runs: int) -> dict:
    from pdfs_host.device import Device
    from pdfs_host.emulator.qemu_board import QemuBoard
    from pdfs_host.protocol import FrameDecoder
    from pdfs_host.protocol import messages as m

    first, ping = [], []
    for _ in range(runs):
        t0 = time.monotonic()
        board = QemuBoard(elf)
        dec, got = FrameDecoder(), None
        try:
            while got is None and time.monotonic() - t0 < 20:
                data = board.read()
                if data and dec.feed(data):
                    got = time.monotonic() - t0
                elif not data:
                    time.sleep(0.0005)
        finally:
            board.close()
        first.append(got)
    board = QemuBoard(elf)
    try:
        import threading

        from pdfs_host.emulator.pty_port import TcpPort
        from pdfs_host.emulator.qemu_board import bridge

        tcp, stop = TcpPort(0), threading.Event()
        th = threading.Thread(target=bridge, args=(board, [tcp], stop.is_set), daemon=True)
        th.start()
        with Device.open(tcp.url) as dev:
            dev.connect()
            for _ in range(50):
                t = time.monotonic()
                dev.request(m.Ping())
                ping.append(time.monotonic() - t)
        stop.set()
        th.join(5)
        tcp.close()
    finally:
        board.close()
    return {
        "start_to_first_frame_s_median": round(statistics.median(first), 4),
        "start_to_first_frame_s_min": round(min(first), 4),
        "start_to_first_frame_s_max": round(max(first), 4),
        "ping_round_trip_ms_median": round(1000 * statistics.median(ping), 3),
        "runs": runs,
        "pings": len(ping),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    from pdfs_host.emulator import qemu_board

    elf = qemu_board.default_elf()
    if not elf.is_file():
        elf = qemu_board.build_elf(quiet=False)
    res = measure(elf, args.runs)
    from pdfs_core.cpu_features import cpu_model

    res.update(elf=str(elf), cpu=cpu_model(), cpus=os.cpu_count(), loadavg=list(os.getloadavg()))
    print(json.dumps(res, indent=1) if args.json else
          f"start to first frame: median {res['start_to_first_frame_s_median']} s "
          f"({res['start_to_first_frame_s_min']}-{res['start_to_first_frame_s_max']}, {args.runs} runs); "
          f"PING round trip median {res['ping_round_trip_ms_median']} ms ({res['cpu']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
