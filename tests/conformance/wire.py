"""A raw protocol client for the conformance suite: it writes frames byte for byte as given
(any version, seq or payload; retries with the same seq) and keeps every frame the board
sends, with the board time of the latest telemetry as the clock, so that waits are in board
time ("no reply within 100 ms of board time").

It uses pdfs_host's transport and decoder only (no Device: its retries and seq numbering are
what is under test)."""

from __future__ import annotations

import threading
import time

from pdfs_host.protocol import codes
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.framing import FrameDecoder
from pdfs_host.transport import Transport

REPLIES = (m.Ack, m.Nack, m.Info, m.ParamValue)


class Wire:
    def __init__(self, port: str, wall_scale: float | None = None) -> None:
        """wall_scale: wait `board_s * wall_scale` wall seconds instead of board time (a board
        whose clock and TX run at another pace, as the board build under QEMU)."""
        self.wall_scale = wall_scale
        self.transport = Transport(port)
        self.decoder = FrameDecoder()
        self.frames: list[tuple[int, m.Message]] = []   # (device seq, message)
        self.board_us: int | None = None                # t_us of the latest TELEMETRY
        self._cv = threading.Condition()
        self._tx = threading.Lock()     # one writer at a time: a frame is never split
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()
        self.seq = 100

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.transport.close()

    def _read(self) -> None:
        while not self._stop.is_set():
            data = self.transport.read(0.02)
            if not data:
                continue
            for f in self.decoder.feed(data):
                msg = m.decode_message(f)
                with self._cv:
                    self.frames.append((f.seq, msg))
                    if isinstance(msg, m.Telemetry):
                        self.board_us = msg.t_us
                    self._cv.notify_all()

    # ---------------------------------------------------------------- sending
    def send(self, wire: bytes) -> int:
        """Writes one frame as is; returns the index of the first frame received after it."""
        with self._cv:
            mark = len(self.frames)
        with self._tx:
            self.transport.write(wire)
        return mark

    def idle_fill(self, n: int) -> None:
        """n idle 0x00 bytes (not frames, not errors: protocol.md Framing)."""
        with self._tx:
            self.transport.write(b"\x00" * n)

    def next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFF
        return self.seq

    def command(self, msg: m.Message, seq: int | None = None, wait_s: float = 0.3):
        """Sends msg (a new seq unless given) and returns (seq, its reply or None)."""
        seq = self.next_seq() if seq is None else seq
        mark = self.send(msg.encode(seq))
        return seq, self.reply(msg.TYPE, seq, mark, wait_s)

    # ---------------------------------------------------------------- waiting
    def wait(self, pred, board_s: float, since: int = 0, wall_s: float = 10.0):
        """The first frame from index `since` on with pred(seq, msg), waiting until `board_s`
        of board time (telemetry clock) and of wall time have passed (the emulator runs paced,
        --realtime; `wall_s` bounds the wait); None if none came."""
        t0 = time.monotonic()
        deadline = t0 + (wall_s if self.wall_scale is None else board_s * self.wall_scale)
        with self._cv:
            start = self.board_us
            i = since
            while True:
                while i < len(self.frames):
                    if pred(*self.frames[i]):
                        return self.frames[i][1]
                    i += 1
                # board time, and as much wall time (a burst of late telemetry after a long
                # flash operation moves the board clock faster than the board replies)
                if (self.wall_scale is None and start is not None and self.board_us is not None
                        and self.board_us - start > board_s * 1e6 and time.monotonic() - t0 > board_s):
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(min(left, 0.05))
                if start is None:
                    start = self.board_us

    def reply(self, req_type: int, req_seq: int, since: int, board_s: float = 0.3):
        return self.wait(lambda s, msg: isinstance(msg, REPLIES) and (msg.req_type, msg.req_seq) == (req_type, req_seq),
                         board_s, since)

    def replies(self, req_type: int, req_seq: int, since: int) -> list[m.Message]:
        with self._cv:
            return [msg for _, msg in self.frames[since:]
                    if isinstance(msg, REPLIES) and (msg.req_type, msg.req_seq) == (req_type, req_seq)]

    def of(self, cls, since: int = 0) -> list:
        with self._cv:
            return [msg for _, msg in self.frames[since:] if isinstance(msg, cls)]

    def mark(self) -> int:
        with self._cv:
            return len(self.frames)

    def event(self, code: int, since: int, board_s: float):
        return self.wait(lambda s, msg: isinstance(msg, m.Event) and msg.code == code, board_s, since)

    def run(self, board_s: float, keepalive: bool = False, fixes: tuple | None = None) -> None:
        """Lets `board_s` of board time pass; with keepalive a PING every 100 ms, with fixes
        (x, y, yaw) a POS_FIX every 50 ms instead."""
        with self._cv:
            self._cv.wait_for(lambda: self.board_us is not None, timeout=5.0)
            end = self.board_us + board_s * 1e6
        deadline = time.monotonic() + 10 * board_s + 5
        while time.monotonic() < deadline:
            with self._cv:
                if self.board_us >= end:
                    return
            if fixes is not None:
                x, y, yaw = fixes
                self.send(m.PosFix(x_0p1mm=round(x * 1e4), y_0p1mm=round(y * 1e4),
                                   yaw_1e4rad=round(yaw * 1e4), age_ms=0).encode(self.next_seq()))
                time.sleep(0.05)
            elif keepalive:
                self.send(m.Ping().encode(self.next_seq()))
                time.sleep(0.1)
            else:
                time.sleep(0.02)
        raise AssertionError("board time did not advance")

    def info(self) -> m.Info:
        _, r = self.command(m.Hello())
        assert isinstance(r, m.Info), r
        return r

    def handshake(self, tries: int = 20) -> m.Info:
        """A lone delimiter (ends whatever partial frame the board holds), then HELLO until
        INFO: the first bytes after opening a port are never assumed to arrive."""
        self.idle_fill(1)
        for _ in range(tries):
            _, r = self.command(m.Hello(), wait_s=0.2)
            if isinstance(r, m.Info):
                return r
        raise AssertionError("the board never answered HELLO")

    def reboot(self, reason: int | None = codes.ResetReason.SOFTWARE) -> None:
        """REBOOT, then wait for BOOT (with this reset reason unless None) and the first
        telemetry after it."""
        mark = self.mark()
        seq, r = self.command(m.Reboot())
        assert isinstance(r, m.Ack), r
        boot = self.wait(lambda s, msg: isinstance(msg, m.Event) and msg.code == codes.EventCode.BOOT,
                         board_s=5.0, since=mark, wall_s=10.0)
        with self._cv:
            seen = [type(x).__name__ for _, x in self.frames[mark:]]
        assert boot is not None and (reason is None or boot.value == reason), (boot, seen[:12], len(seen))
        after = self.mark()
        assert self.wait(lambda s, msg: isinstance(msg, m.Telemetry), 1.0, after) is not None
