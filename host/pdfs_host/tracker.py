"""The tank's tracker stream (docs/contracts.md section 8): UDP datagrams of ASCII lines
``t x y yaw`` (tracker time s, tank-frame metres, yaw rad CCW from +x); extra trailing
fields are ignored, lines starting with ``#`` are comments. ``pdfs trial --tracker
udp://HOST:PORT`` binds HOST:PORT and reads it.

``Fix.host_t`` is the fix's arrival on this host. On Linux the kernel stamps each datagram
as it arrives (``SO_TIMESTAMPNS``), so the arrival time does not depend on when the program
gets round to reading the socket (a trial merges fixes with the board's frames by arrival);
elsewhere, with a clock other than ``time.monotonic``, or where the kernel does not stamp
on arrival within 0.5 s of opening, it is the clock at the read.
"""

from __future__ import annotations

import math
import select
import socket
import struct
import sys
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


# Linux's SO_TIMESTAMPNS (asm-generic/socket.h; also SCM_TIMESTAMPNS): Python's socket
# module does not export it. The control message holds a struct timespec (CLOCK_REALTIME).
_SO_TIMESTAMPNS = 35
_TIMESPEC = struct.Struct("@ll")


def _kernel_stamps(sock: socket.socket) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


def _await_arrival_stamps(timeout: float = 0.5) -> bool:
    """Wait until the kernel stamps datagrams as they arrive; False if it does not by ``timeout``.

    Linux turns receive stamping on lazily: the first ``SO_TIMESTAMPNS`` socket schedules work
    that flips a global switch (``net_enable_timestamp``, net/core/dev.c), and a datagram that
    arrives before that work has run is stamped when it is read instead (net/socket.c: "Race
    occurred between timestamp enabling and packet receiving"). Seen here on about 1 fresh
    process in 20. A stamped loopback probe, read a few ms after it is sent, tells which case
    holds; the switch stays on while the tracker socket keeps its option set.
    """
    try:
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    except OSError:
        return False
    try:
        probe.bind(("127.0.0.1", 0))
        probe.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
        probe.settimeout(0.1)
        anc_size = socket.CMSG_SPACE(_TIMESPEC.size)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            probe.sendto(b"p", probe.getsockname())
            time.sleep(0.003)
            _, anc, _, _ = probe.recvmsg(16, anc_size)
            read_rt = time.time()
            for level, kind, data in anc:
                if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
                    sec, nsec = _TIMESPEC.unpack_from(data)
                    if read_rt - (sec + nsec * 1e-9) >= 0.0015:   # stamped on arrival, not at the read
                        return True
        return False
    except OSError:
        return False
    finally:
        probe.close()


def realtime_offset(tries: int = 3) -> float:
    """``CLOCK_REALTIME - CLOCK_MONOTONIC`` now, from the tightest of a few bracketed samples:
    a thread preempted between reading the two clocks would otherwise be off by the whole
    preemption (milliseconds on a loaded machine), and stamp a fix that much too early."""
    best_width, best = float("inf"), 0.0
    for _ in range(tries):
        m1 = time.monotonic()
        r = time.time()
        m2 = time.monotonic()
        if m2 - m1 < best_width:
            best_width, best = m2 - m1, r - 0.5 * (m1 + m2)
    return best


def _arrival(ancdata, now: float, offset: float | None = None) -> float:
    """Monotonic arrival time from a datagram's kernel stamp (``now`` when it has none);
    ``offset`` is :func:`realtime_offset`, measured once per read."""
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            sec, nsec = _TIMESPEC.unpack_from(data)
            t = sec + nsec * 1e-9 - (realtime_offset() if offset is None else offset)
            return min(now, t)   # never later than the read (a realtime clock step is no arrival)
    return now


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
        # kernel arrival stamps are CLOCK_REALTIME, converted to time.monotonic only
        # (and only once the kernel really stamps on arrival: see _await_arrival_stamps)
        self.kernel_stamps = (clock is time.monotonic and _kernel_stamps(sock)
                              and _await_arrival_stamps())
        self._anc_size = socket.CMSG_SPACE(_TIMESPEC.size) if self.kernel_stamps else 0

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    def read(self, timeout: float = 0.0) -> list[Fix]:
        """The fixes that arrived, in arrival order, waiting up to ``timeout`` s for the first."""
        out: list[Fix] = []
        ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout))
        if not ready:
            return out
        offset = realtime_offset() if self.kernel_stamps else 0.0
        while True:
            try:
                if self.kernel_stamps:
                    data, anc, _, _ = self._sock.recvmsg(65536, self._anc_size)
                    now = _arrival(anc, self.clock(), offset)
                else:
                    data = self._sock.recv(65536)
                    now = self.clock()
            except BlockingIOError:
                return out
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
