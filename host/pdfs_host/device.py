"""The board as an object: handshake, request/reply, a reader that dispatches what the board
sends, and link counters. Works the same on any :class:`~pdfs_host.transport.Transport`
(a real board, the emulator's pty or socket, ``loop://`` in tests).

- :meth:`Device.connect` sends ``HELLO`` until ``INFO`` comes back (pyserial flushes on
  open and the board may be mid-frame: the first bytes are never assumed to be seen), then
  checks the protocol version and the observation spec.
- :meth:`Device.request` matches the reply by the echoed request type and seq, retries on
  timeout with the same frame, same seq (protocol.md "Retries": the board answers a retry
  of a command it already took with the same reply and does not act twice), and raises
  :class:`DeviceNack` on a NACK.
- A reader thread decodes frames and calls every listener with ``(msg, seq, host_t)``
  for each frame (replies included), so a trial logs frames as they arrive. ``host_t`` is
  the arrival stamp of the read that completed the frame, taken through
  :attr:`Device.arrivals` (:class:`~pdfs_host.arrival.ArrivalOrder`), whose horizon tells a
  consumer merging frames with another source (the trial's tracker fixes) when every frame
  that arrived before a given time has reached the listeners.
- :class:`LinkStats`: lost frames from seq gaps, telemetry lost on the link from
  ``tel_seq`` gaps minus ``tel_dropped`` growth (exact), CRC and framing errors, board resets.
  The board's own counters (its drops by kind, the errors and seq gaps it saw) come with
  ``INFO`` (:meth:`Device.board_counters`).
"""

from __future__ import annotations

import threading
import time
from dataclasses import asdict, dataclass
from typing import Callable

from pdfs_core.spec import obs_v1
from pdfs_host.arrival import ArrivalOrder
from pdfs_host.errors import PdfsError
from pdfs_host.protocol import codes
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.framing import PROTOCOL_VERSION, FrameDecoder
from pdfs_host.transport import Transport

SUPPORTED_SPEC = obs_v1.SPEC_ID
REPLY_TYPES = (m.Ack, m.Nack, m.Info, m.ParamValue, m.Health)

Listener = Callable[[m.Message, int, float], None]


class DeviceNack(PdfsError):
    """The board answered a request with NACK."""

    def __init__(self, request: m.Message, nack: m.Nack, hint: str | None = None):
        self.request = request
        self.nack = nack
        self.code = nack.error
        what = codes.type_name(request.TYPE)
        detail = f" (detail {nack.detail})" if nack.detail else ""
        super().__init__(f"the board refused {what}: {codes.error_text(nack.error)}{detail}", hint=hint)


class NoAnswer(PdfsError):
    """No reply within the timeout after all retries."""


@dataclass
class LinkStats:
    frames: int = 0            # CRC-good frames received
    crc_errors: int = 0        # frames dropped for a CRC mismatch
    framing_errors: int = 0    # frames dropped for COBS/length errors
    bad_messages: int = 0      # CRC-good frames with a wrong version, type or length
    lost_frames: int = 0       # device frames missing by seq gaps (any type)
    telemetry: int = 0         # TELEMETRY frames received
    telemetry_lost: int = 0    # tel_seq gaps minus tel_dropped growth (lost on the link)
    board_dropped: int = 0     # growth of tel_dropped (telemetry dropped on the board, no TX room)
    resets: int = 0            # board resets seen (BOOT events, tel_seq going back)
    retries: int = 0           # requests sent again (same frame) for want of a reply
    bytes_in: int = 0

    @property
    def corrupted_frames(self) -> int:
        return self.crc_errors + self.framing_errors

    def to_dict(self) -> dict:
        d = asdict(self)
        d["corrupted_frames"] = self.corrupted_frames
        return d


class _Pending:
    __slots__ = ("event", "reply")

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reply: m.Message | None = None


class Device:
    """A board (or the emulator) on a transport. Use as a context manager."""

    def __init__(self, transport: Transport, *, reply_timeout: float = 0.4, retries: int = 3,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.transport = transport
        self.port = transport.port
        self.reply_timeout = reply_timeout
        self.retries = retries
        self.clock = clock
        self.arrivals = ArrivalOrder(clock)
        self.info: m.Info | None = None
        self.stats = LinkStats()
        self._decoder = FrameDecoder()
        self._seq = 0
        self._tx_lock = threading.Lock()
        self._lock = threading.Lock()
        self._pending: dict[tuple[int, int], _Pending] = {}
        self._listeners: list[Listener] = []
        self._last_rx_seq: int | None = None
        self._last_tel: tuple[int, int] | None = None  # (tel_seq, tel_dropped)
        self._since_tel = 0  # seq gaps counted since the last telemetry frame
        self._foreign_version: int | None = None
        self.last_rx_host_t: float | None = None
        self.last_telemetry: m.Telemetry | None = None
        self._error: PdfsError | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._reader, name=f"pdfs-reader {self.port}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ lifecycle

    @classmethod
    def open(cls, port: str, baudrate: int = 115200, **kwargs) -> "Device":
        return cls(Transport(port, baudrate=baudrate), **kwargs)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.transport.close()

    def __enter__(self) -> "Device":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def error(self) -> PdfsError | None:
        """The reader's fatal error (lost connection), if any."""
        return self._error

    def add_listener(self, fn: Listener) -> None:
        with self._lock:
            self._listeners.append(fn)

    def remove_listener(self, fn: Listener) -> None:
        with self._lock:
            if fn in self._listeners:
                self._listeners.remove(fn)

    # ------------------------------------------------------------------ sending

    def send(self, msg: m.Message) -> int:
        """Send one frame; returns its seq."""
        if self._error is not None:
            raise self._error
        with self._tx_lock:
            seq = self._seq
            self._seq = (self._seq + 1) & 0xFF
            self.transport.write(msg.encode(seq))
        return seq

    def request(self, msg: m.Message, *, timeout: float | None = None, retries: int | None = None,
                nack_hint: str | None = None,
                on_retry_nack: Callable[[m.Nack], bool] | None = None) -> m.Message:
        """Send ``msg`` and return its reply (ACK, INFO, PARAM_VALUE or HEALTH).

        Resends the same frame (same seq) after each ``timeout`` up to ``retries`` more
        times: a board that took the first one answers with the reply it gave then, without
        acting twice (protocol.md "Retries"). A NACK raises :class:`DeviceNack`, unless it
        answers a retry and ``on_retry_nack(nack)`` says the first attempt has already taken
        effect (a retry that reached the board after its 2 s reply memory is acted on anew).
        """
        timeout = self.reply_timeout if timeout is None else timeout
        retries = self.retries if retries is None else retries
        waiter = _Pending()
        with self._tx_lock:
            seq = self._seq
            self._seq = (self._seq + 1) & 0xFF
        key = (msg.TYPE, seq)
        wire = msg.encode(seq)
        with self._lock:
            self._pending[key] = waiter
        try:
            for attempt in range(retries + 1):
                if self._error is not None:
                    raise self._error
                with self._tx_lock:
                    self.transport.write(wire)
                if attempt > 0:
                    self.stats.retries += 1
                if waiter.event.wait(timeout):
                    reply = waiter.reply
                    if isinstance(reply, m.Nack):
                        if attempt > 0 and on_retry_nack is not None and on_retry_nack(reply):
                            return m.Ack(req_type=reply.req_type, req_seq=reply.req_seq)
                        raise DeviceNack(msg, reply, hint=nack_hint)
                    assert reply is not None
                    return reply
                if self._error is not None:
                    raise self._error
        finally:
            with self._lock:
                self._pending.pop(key, None)
        raise NoAnswer(f"the board did not answer {codes.type_name(msg.TYPE)} on {self.port} "
                       f"({retries + 1} tries, {timeout:g} s each)",
                       hint="check the link; the board may be busy, reset or hung")

    def board_counters(self, timeout: float | None = None) -> dict[str, int]:
        """The board's own link counters now (a fresh ``INFO``; protocol.md "Counters"):
        its transmit drops by kind, the CRC and framing errors, seq gaps, repeats and
        retries it saw in what this host sent, and the bytes its receiver lost."""
        info = self.request(m.Hello(), timeout=timeout)
        assert isinstance(info, m.Info)
        return info.link_counters()

    # ------------------------------------------------------------------ handshake

    def connect(self, attempts: int = 6, timeout: float = 0.4) -> m.Info:
        """HELLO until INFO; check protocol version and spec. Returns the INFO."""
        if self._error is not None:
            raise self._error
        # A lone delimiter ends whatever partial frame the board's receiver holds.
        self.transport.write(b"\x00")
        bytes_before = self._decoder.bytes_in
        try:
            info = self.request(m.Hello(), timeout=timeout, retries=attempts - 1)
        except NoAnswer:
            raise self._no_answer(bytes_before) from None
        except DeviceNack as exc:
            if exc.code == codes.ErrorCode.E_PROTO_VERSION:
                raise PdfsError(f"the board on {self.port} does not speak protocol version {PROTOCOL_VERSION}",
                                hint="flash matching firmware (`pdfs flash --firmware`) or use the pdfs that matches it") from None
            raise
        assert isinstance(info, m.Info)
        if info.proto_version != PROTOCOL_VERSION:
            raise PdfsError(f"the board on {self.port} speaks protocol version {info.proto_version}, "
                            f"this pdfs speaks {PROTOCOL_VERSION}",
                            hint="flash matching firmware (`pdfs flash --firmware`) or use the pdfs that matches it")
        if info.spec_id != SUPPORTED_SPEC:
            raise PdfsError(f"the firmware on {self.port} (build {info.build_id}) uses observation spec "
                            f"{info.spec_id!r}, this pdfs expects {SUPPORTED_SPEC!r}",
                            hint="flash firmware built from this toolchain (`pdfs flash --firmware`)")
        self.info = info
        return info

    def _no_answer(self, bytes_before: int) -> PdfsError:
        if self._foreign_version is not None:
            return PdfsError(f"the board on {self.port} sends protocol version {self._foreign_version} frames, "
                             f"this pdfs speaks {PROTOCOL_VERSION}",
                             hint="flash matching firmware (`pdfs flash --firmware`) or use the pdfs that matches it")
        if self._decoder.bytes_in > bytes_before and self.stats.frames == 0:
            return PdfsError(f"bytes arrive on {self.port} but no valid pdfs frame",
                             hint="wrong baud rate, or the board runs other firmware: `pdfs flash --firmware`")
        return PdfsError(f"no board answering on {self.port}",
                         hint="check that the board is powered and runs the pdfs firmware "
                              "(`pdfs flash --firmware`), or that the emulator is running")

    # ------------------------------------------------------------------ scales

    def accel_lsb_per_g(self) -> int:
        return self._require_info().accel_lsb_per_g

    def gyro_lsb_per_dps_x10(self) -> int:
        return self._require_info().gyro_lsb_per_dps_x10

    def _require_info(self) -> m.Info:
        if self.info is None:
            raise PdfsError("no INFO from the board yet", hint="connect() first")
        return self.info

    # ------------------------------------------------------------------ reader

    def _reader(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.transport.read(0.02)
            except PdfsError as exc:
                if self._stop.is_set():
                    return
                self._error = exc
                with self._lock:
                    pending = list(self._pending.values())
                for p in pending:
                    p.event.set()
                return
            if not data:
                continue
            now = self.arrivals.stamp(self)
            try:
                for frame in self._decoder.feed(data):
                    self._handle(frame, now)
            finally:
                self.arrivals.done(self)   # every frame of these bytes is with the listeners
            self.stats.crc_errors = self._decoder.crc_errors
            self.stats.framing_errors = self._decoder.framing_errors
            self.stats.bytes_in = self._decoder.bytes_in

    def _handle(self, frame, now: float) -> None:
        self.stats.frames += 1
        try:
            msg = m.decode_message(frame)
        except m.MessageError as exc:
            self.stats.bad_messages += 1
            if exc.code == codes.ErrorCode.E_PROTO_VERSION:
                self._foreign_version = frame.ver
            self._count_seq(frame.seq, boot=False)
            return
        self.last_rx_host_t = now
        boot = isinstance(msg, m.Event) and msg.code == codes.EventCode.BOOT
        self._count_seq(frame.seq, boot=boot)
        if boot:
            self.stats.resets += 1
            self._last_tel = None
            self._since_tel = 0
        if isinstance(msg, m.Telemetry):
            self._count_telemetry(msg)
            self._since_tel = 0
        if isinstance(msg, REPLY_TYPES):
            key = (msg.req_type, msg.req_seq)  # type: ignore[attr-defined]
            with self._lock:
                waiter = self._pending.get(key)
            if waiter is not None and not waiter.event.is_set():
                waiter.reply = msg
                waiter.event.set()
        with self._lock:
            listeners = list(self._listeners)
        for fn in listeners:
            fn(msg, frame.seq, now)

    def _count_seq(self, seq: int, boot: bool) -> None:
        if self._last_rx_seq is not None and not boot:
            gap = (seq - self._last_rx_seq - 1) & 0xFF
            self.stats.lost_frames += gap
            self._since_tel += gap
        self._last_rx_seq = seq

    def _count_telemetry(self, tel: m.Telemetry) -> None:
        self.stats.telemetry += 1
        self.last_telemetry = tel
        if self._last_tel is not None:
            last_seq, last_drop = self._last_tel
            if tel.tel_seq <= last_seq:
                # tel_seq went back: a reset whose BOOT frame was lost; the seq restart since
                # the last sample is not a loss
                self.stats.resets += 1
                self.stats.lost_frames -= self._since_tel
            else:
                dropped = max(0, tel.tel_dropped - last_drop)
                gap = tel.tel_seq - last_seq - 1
                self.stats.board_dropped += dropped
                self.stats.telemetry_lost += max(0, gap - dropped)
        self._last_tel = (tel.tel_seq, tel.tel_dropped)
