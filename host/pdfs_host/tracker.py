"""The tank's tracker stream (docs/contracts.md section 8): UDP datagrams of ASCII lines
``t x y yaw`` (tracker time s, tank-frame metres, yaw rad CCW from +x); extra trailing
fields are ignored, lines starting with ``#`` are comments. ``pdfs trial --tracker
udp://HOST:PORT`` binds HOST:PORT and reads it.
"""

from __future__ import annotations

import math
import select
import socket
import time
from dataclasses import dataclass
from urllib.parse import urlsplit

from pdfs_host.errors import PdfsError


@dataclass(frozen=True)
class Fix:
    t: float        # tracker time, s
    x: float        # tank frame, m
    y: float
    yaw: float      # rad, wrapped to (-pi, pi]
    host_t: float   # host clock when it arrived


def wrap_angle(a: float) -> float:
    w = math.atan2(math.sin(a), math.cos(a))
    return math.pi if w <= -math.pi else w


def parse_url(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    if parts.scheme != "udp" or not parts.hostname or parts.port is None:
        raise PdfsError(f"tracker URL {url!r} is not of the form udp://HOST:PORT",
                        hint="e.g. --tracker udp://0.0.0.0:9870 (the address this host receives on)")
    return parts.hostname, parts.port


def parse_line(line: str, host_t: float) -> Fix | None:
    """A fix from one line, or None for a comment/blank. ValueError if malformed."""
    line = line.strip()
    if not line or line.startswith("#"):
        return None
    fields = line.split()
    if len(fields) < 4:
        raise ValueError(f"expected 't x y yaw', got {line!r}")
    t, x, y, yaw = (float(v) for v in fields[:4])
    if not all(math.isfinite(v) for v in (t, x, y, yaw)):
        raise ValueError(f"non-finite value in {line!r}")
    return Fix(t=t, x=x, y=y, yaw=wrap_angle(yaw), host_t=host_t)


class TrackerStream:
    """A bound UDP socket yielding fixes. ``read(timeout)`` returns the fixes that arrived."""

    def __init__(self, url: str, clock=time.monotonic) -> None:
        self.url = url
        host, port = parse_url(url)
        self.clock = clock
        self.fixes = 0
        self.bad_lines = 0
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise PdfsError(f"tracker host {host!r} does not resolve: {exc}",
                            hint="use an IP address of this machine, e.g. udp://0.0.0.0:PORT") from None
        family, _, _, _, addr = infos[0]
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.bind(addr)
        except OSError as exc:
            sock.close()
            raise PdfsError(f"cannot receive the tracker stream on {url}: {exc.strerror}",
                            hint="another program holds that UDP port, or the address is not this machine's") from None
        sock.setblocking(False)
        self._sock = sock

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    def read(self, timeout: float = 0.0) -> list[Fix]:
        out: list[Fix] = []
        ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout))
        if not ready:
            return out
        while True:
            try:
                data = self._sock.recv(65536)
            except BlockingIOError:
                return out
            now = self.clock()
            for line in data.decode("ascii", "replace").splitlines():
                try:
                    fix = parse_line(line, now)
                except ValueError:
                    self.bad_lines += 1
                    continue
                if fix is not None:
                    self.fixes += 1
                    out.append(fix)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "TrackerStream":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
