"""The emulated tank tracker's output: the plant's tracker model (noise, latency, dropouts)
sent as UDP datagrams, one ASCII line each, `t x y yaw\\n` (docs/contracts.md section 8):
`t` the tracker's clock (the emulator's virtual time, s), `x y` tank frame m, `yaw` rad.

The datagrams go to the address the host binds (`udp://127.0.0.1:PORT` by default; the
emulator picks a free port and publishes it in the registry, pdfs_host.emulator_registry,
so that `pdfs trial` finds it without `--tracker`). Nothing listens until a trial runs:
datagrams sent meanwhile are simply not received, as a tank's camera bridge keeps sending
whether or not anybody records.
"""

from __future__ import annotations

import math
import socket

from pdfs_host.errors import PdfsError
from pdfs_host.tracker import parse_url


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody holds right now on host (the host binds it later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def format_fix(t: float, x: float, y: float, yaw: float) -> str:
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    if yaw <= -math.pi:
        yaw = math.pi
    return f"{t:.4f} {x:.5f} {y:.5f} {yaw:.5f}\n"


class TrackerOut:
    """Sends each fix of the tracker model as one datagram to `url`."""

    def __init__(self, model, url: str) -> None:
        self.model = model
        self.url = url
        host, port = parse_url(url)
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise PdfsError(f"tracker address {host!r} does not resolve: {exc}",
                            hint="give an IP address, e.g. --tracker udp://127.0.0.1:9870") from None
        family, _, _, _, self._addr = infos[0]
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self.sent = 0
        self.send_errors = 0
        self.last_fix: tuple[float, float, float, float] | None = None
        self._due = model.next_due_t()   # this object is the model's only caller: kept fresh by update

    def due(self, t: float) -> bool:
        """Whether `update(t, ...)` would measure or send anything (else it may be skipped)."""
        return t + 1e-12 >= self._due

    def update(self, t: float, pose) -> list[tuple[float, float, float, float]]:
        """Advances the tracker model to virtual time t; sends and returns the fixes that
        became available (as sent, i.e. rounded to the line's decimals)."""
        out = []
        for fix in self.model.update(t, pose):
            line = format_fix(*fix[:4])
            try:
                self._sock.sendto(line.encode("ascii"), self._addr)
                self.sent += 1
            except OSError:       # nobody bound yet (ECONNREFUSED from an earlier ICMP), buffer full
                self.send_errors += 1
            sent = (round(fix[0], 4), round(fix[1], 5), round(fix[2], 5), fix[3])   # as the line says
            self.last_fix = sent
            out.append(sent)
        self._due = self.model.next_due_t()
        return out

    def close(self) -> None:
        self._sock.close()
