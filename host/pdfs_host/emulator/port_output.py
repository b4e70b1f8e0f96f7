"""The board's output on its way to the ports the host opens (pty, TCP), and the host's bytes
read ahead of the board's line.

A port whose reader makes no progress for UNATTENDED_S of wall time (nobody has the pty open,
or a client that stopped reading) is *unattended*: it exerts no backpressure and its queue is
capped (bytes beyond are lost, counted as host_overrun_bytes), as a board's output into an
unread port would be lost. An attended port whose queue passes TX_QUEUE_SOFT holds the
lockstep back until the host reads (backpressure, pacing.py); in the paced regimes (nobody
reading) a queue beyond TX_QUEUE_CAP drops bytes.
"""

from __future__ import annotations

import time

TX_QUEUE_SOFT = 4096          # fast mode: wait for the host to read beyond this
TX_QUEUE_CAP = 16384          # paced mode: bytes beyond this are lost (nobody reads)
RX_PENDING_MAX = 512          # host bytes read ahead of the board's line; the rest wait in the pty


class PortOutput:
    """Bytes for one port, written as the port accepts them."""

    UNATTENDED_S = 0.1

    def __init__(self, port) -> None:
        self.port = port
        self.queue = bytearray()
        self.overrun = 0
        self.written = 0              # bytes the port took (what the host could read)
        self.last_progress = time.monotonic()

    def flush(self, now: float) -> None:
        while self.queue:
            n = self.port.write(bytes(self.queue[:65536]))
            if n <= 0:
                return
            del self.queue[:n]
            self.written += n
            self.last_progress = now
        self.last_progress = now

    def attended(self, now: float) -> bool:
        return now - self.last_progress < self.UNATTENDED_S

    def write_fd(self) -> int | None:
        fd = getattr(self.port, "write_fileno", None)
        return fd() if fd is not None else None

    def flush_and_cap(self, now: float, paced: bool) -> int:
        """Writes what the port takes; drops what is beyond TX_QUEUE_CAP where nobody reads
        (paced, or unattended). Returns the bytes lost."""
        self.flush(now)
        if len(self.queue) > TX_QUEUE_CAP and (paced or not self.attended(now)):
            lost = len(self.queue) - TX_QUEUE_CAP
            del self.queue[TX_QUEUE_CAP:]
            self.overrun += lost
            return lost
        return 0

    def backpressure(self, now: float) -> bool:
        """The host reads, but more slowly than the board writes: the board should wait."""
        return len(self.queue) > TX_QUEUE_SOFT and self.attended(now)


def port_name(port) -> str:
    return getattr(port, "path", None) or getattr(port, "url", "?")
