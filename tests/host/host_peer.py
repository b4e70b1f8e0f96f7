"""A protocol test peer (the version pdfs_host speaks) for the host tests: the far end of a pty (or a TCP socket) that
answers like a board, so the device object and the commands are tested over a real
serial/socket path before (and besides) the emulator.

It is a TEST PEER, not a product part: the kinematics are a toy (speed grows with
frequency x amplitude, the bias turns it), the sensors are constants. It speaks the
protocol through host/pdfs_host/protocol only, paces its board clock at ``speed`` x real
time, plays the tracker (UDP `t x y yaw` lines to the host), and can inject faults:
corrupted TX bytes, going silent, a reset, a sensor fault.
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import random
import select
import socket
import threading
import time
import tty
import zlib
from dataclasses import dataclass, field

from pdfs_host import emulator_registry
from pdfs_host.protocol import codes
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.framing import PROTOCOL_VERSION, FrameDecoder, encode_frame

C = codes.ErrorCode


@dataclass
class PeerConfig:
    speed: float = 4.0                 # board seconds per real second
    build_id: str = "testpeer-sim"
    spec_id: str = "obs_v1"
    proto_version: int = PROTOCOL_VERSION  # what INFO says
    wire_version: int = PROTOCOL_VERSION   # the ver byte of its frames, and the one it accepts
    dims: tuple = (12, 64, 64, 3)
    answer: bool = True                # False: never answer anything (a dead board)
    corrupt_rate: float = 0.0          # per TX byte
    silent_at: float | None = None     # board time at which it stops sending (host sees silence)
    reset_at: float | None = None      # board time of a reset (BOOT, counters restart)
    sensor_fault_at: float | None = None
    fix_hz: float = 30.0
    start_pose: tuple = (0.5, -0.2, 0.3)
    host_timeout_s: float = 5.0           # board s; generous: the peer shares the GIL with the host under test
    seed: int = 1
    ignore_first: int = 0              # drop this many host frames (a board that missed them)
    max_policy_bytes: int = 16384
    register: bool = True              # write the emulator registry entry (tracker discovery)
    drop_events: tuple = ()            # event codes never sent (frames lost on the link)
    end_field: bool = True             # flags END carries the last end reason (firmware >= this)


@dataclass
class PeerLog:
    received: list = field(default_factory=list)      # decoded host messages
    corrupted_frames: int = 0
    corrupted_tel_seqs: set = field(default_factory=set)
    resets: int = 0
    fixes_sent: int = 0


class Peer:
    def __init__(self, cfg: PeerConfig | None = None, transport: str = "pty") -> None:
        self.cfg = cfg or PeerConfig()
        self.log = PeerLog()
        self.rng = random.Random(self.cfg.seed)
        self._dec = FrameDecoder()
        self._seq = 0
        self._stop = threading.Event()
        self._listen = None
        if transport == "pty":
            master, slave = os.openpty()
            tty.setraw(slave)
            tty.setraw(master)
            self.port = os.ttyname(slave)
            self._slave = slave
            self._fd = master
        else:
            self._listen = socket.socket()
            self._listen.bind(("127.0.0.1", 0))
            self._listen.listen(1)
            self.port = f"socket://127.0.0.1:{self._listen.getsockname()[1]}"
            self._slave = None
            self._fd = None
        self.tracker_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        self.tracker_port = probe.getsockname()[1]
        probe.close()
        self.tracker_url = f"udp://127.0.0.1:{self.tracker_port}"
        if self.cfg.register:
            emulator_registry.register(self.port, self.tracker_url)
        self.policy_blob = b""
        self._boot()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ board state
    def _boot(self, reason: int = 0) -> None:
        self.t0 = time.monotonic()
        self.t_board = 0.0
        self.reset_reason = reason
        self.tel_seq = 0
        self.tel_dropped = 0
        self.replies: dict = {}  # (type, seq, payload) -> reply, for host retries
        self._remember = None    # the request being handled, when its reply is remembered
        self.state = codes.State.IDLE
        self.trial: dict | None = None
        self.gait = [0.0, 0.0, 0.0]
        self.x, self.y, self.yaw = self.cfg.start_pose
        self.next_tel = 0.0
        self.next_fix = 0.0
        self.last_host_rx = 0.0
        self.upload: dict | None = None
        self.sensor_fault = False
        self.silent = False

    def board_time(self) -> float:
        return (time.monotonic() - self.t0) * self.cfg.speed

    # ------------------------------------------------------------ io
    def _send(self, msg: m.Message) -> None:
        key = self._remember
        if key is not None and isinstance(msg, (m.Ack, m.Nack, m.ParamValue)) and \
                (msg.req_type, msg.req_seq) == key[:2]:
            self.replies[key] = msg  # the reply a retry of this request gets
            while len(self.replies) > 4:
                self.replies.pop(next(iter(self.replies)))
        if self.silent or self._fd is None:
            return
        wire = bytearray(msg.encode(self._seq, ver=self.cfg.wire_version))
        self._seq = (self._seq + 1) & 0xFF
        if self.cfg.corrupt_rate:
            hit = False
            for i in range(len(wire)):
                if self.rng.random() < self.cfg.corrupt_rate:
                    wire[i] ^= 1 << self.rng.randrange(8)
                    hit = True
            self.log.corrupted_frames += hit
            if hit and isinstance(msg, m.Telemetry):
                self.log.corrupted_tel_seqs.add(msg.tel_seq)
        try:
            os.write(self._fd, bytes(wire))
        except BlockingIOError:
            if isinstance(msg, m.Telemetry):
                self.tel_dropped = min(65535, self.tel_dropped + 1)
        except OSError:
            pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        if self.cfg.register:
            emulator_registry.unregister(self.port)
        for fd in (self._fd, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        if self._listen is not None:
            self._listen.close()
        self.tracker_sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _run(self) -> None:
        if self._listen is not None:
            self._listen.settimeout(5)
            try:
                conn, _ = self._listen.accept()
            except OSError:
                return
            self._conn = conn
            self._fd = conn.fileno()
        fl = fcntl.fcntl(self._fd, fcntl.F_GETFL)
        fcntl.fcntl(self._fd, fcntl.F_SETFL, fl | os.O_NONBLOCK)
        while not self._stop.is_set():
            try:
                r, _, _ = select.select([self._fd], [], [], 0.002)
            except (OSError, ValueError):
                return
            if r:
                try:
                    data = os.read(self._fd, 4096)
                except BlockingIOError:
                    data = b""
                except OSError as e:
                    if e.errno == errno.EIO:  # host side closed the pty
                        data = b""
                    else:
                        return
                for frame in self._dec.feed(data):
                    self._handle(frame)
            self._tick()

    # ------------------------------------------------------------ time
    def _tick(self) -> None:
        now = self.board_time()
        cfg = self.cfg
        while self.t_board + 0.01 <= now:
            self.t_board += 0.01
            t = self.t_board
            if cfg.silent_at is not None and t >= cfg.silent_at:
                self.silent = True
            if cfg.reset_at is not None and t >= cfg.reset_at:
                cfg.reset_at = None
                self.log.resets += 1
                self._boot(reason=1)
                if codes.EventCode.BOOT not in cfg.drop_events:
                    self._send(m.Event(t_us=0, code=codes.EventCode.BOOT, value=1))
                return
            self._physics(0.01)
            if self.trial is not None:
                tr = self.trial
                if cfg.sensor_fault_at is not None and t >= cfg.sensor_fault_at and not self.sensor_fault:
                    self.sensor_fault = True
                    self._event(codes.EventCode.SENSOR_FAULT, 0)
                    self._end(codes.EndReason.IMU_FAULT)
                elif t - self.last_host_rx > cfg.host_timeout_s:
                    self._event(codes.EventCode.HOST_TIMEOUT, 0)
                    self._end(codes.EndReason.HOST_TIMEOUT)
                elif t - tr["t_start"] >= tr["horizon"]:
                    self._end(codes.EndReason.HORIZON)
                elif t >= tr["next_cycle"]:
                    self._decide(t)
            self._telemetry(t)
            if t >= self.next_fix:
                self.next_fix = t + 1.0 / cfg.fix_hz
                line = f"{t:.4f} {self.x:.5f} {self.y:.5f} {self.yaw:.5f}\n"
                self.tracker_sock.sendto(line.encode(), ("127.0.0.1", self.tracker_port))
                self.log.fixes_sent += 1

    def _physics(self, dt: float) -> None:
        f, a, b = self.gait
        speed = 0.02 * f * a / 20.0 if self.state == codes.State.TRIAL else 0.0
        self.yaw += math.radians(b) * 0.5 * dt
        self.x += speed * math.cos(self.yaw) * dt
        self.y += speed * math.sin(self.yaw) * dt

    def power_mw(self) -> int:
        f, a, _ = self.gait
        return int(500 + (100 * f * a if self.state == codes.State.TRIAL else 0))

    def _telemetry(self, t: float) -> None:
        self.tel_seq += 1
        f, a, b = self.gait
        st = self.state
        flags = codes.Flag.TRIAL if st == codes.State.TRIAL else 0
        if self.cfg.end_field:
            flags |= (getattr(self, "last_end", 0) & 7) << codes.FLAG_END_SHIFT
        self._send(m.Telemetry(
            t_us=int(round(t * 1e6)) & 0xFFFFFFFF, tel_seq=self.tel_seq, accel=(0, 0, 16384), gyro=(0, 0, 0),
            bus_mv=7400, current_0p1ma=int(self.power_mw() / 7.4 * 10), power_mw=self.power_mw(),
            setpoint_cdeg=(int(a * 100 * math.sin(t * 6)), 0, 0), freq_mhz=int(f * 1000), amp_cdeg=int(a * 100),
            bias_cdeg=int(b * 100), action=(0, 0, 0), state=int(st), flags=int(flags),
            tel_dropped=self.tel_dropped, cycle=self.trial["cycle"] if self.trial else 0))

    def _event(self, code: int, value: int) -> None:
        if code in self.cfg.drop_events:
            return
        self._send(m.Event(t_us=int(round(self.t_board * 1e6)), code=code, value=value))

    def _end(self, reason: int) -> None:
        self.last_end = int(reason) + 1
        self._event(codes.EventCode.TRIAL_ENDED, int(reason))
        self.trial = None
        self.state = codes.State.IDLE
        self.gait = [self.gait[0], 0.0, 0.0]

    def _decide(self, t: float) -> None:
        tr = self.trial
        decided_by = {0: 2, 1: 1, 2: 0}[tr["mode"]]
        if tr["mode"] == 2:   # "onboard": a fixed action for the toy
            self.gait = [3.0, 25.0, 0.0]
        elif tr["mode"] == 1 and tr.get("host_action") is not None:
            a = tr["host_action"]
            self.gait = [3 + 2 * a[0], 20 + 10 * a[1], 10 * a[2]]
        obs = (1.0, 0.0, 0.0, 0.0, 0.0, max(0.0, tr["horizon"] - (t - tr["t_start"])), 1.0,
               0.0, 0.0, 0.0, 0.33, 0.05)
        self._send(m.Cycle(t_us=int(round(t * 1e6)), cycle=tr["cycle"], decided_by=decided_by, obs=obs,
                           action=(0, 0, 0), freq_mhz=int(self.gait[0] * 1000), amp_cdeg=int(self.gait[1] * 100),
                           bias_cdeg=int(self.gait[2] * 100)))
        tr["cycle"] += 1
        tr["next_cycle"] = t + 1.0 / max(self.gait[0], 1.0)

    # ------------------------------------------------------------ requests
    def _handle(self, frame) -> None:
        if self.cfg.ignore_first > 0:
            self.cfg.ignore_first -= 1
            return
        if not self.cfg.answer:
            return
        if frame.ver != self.cfg.wire_version:  # a board of another protocol version
            self._send(m.Nack(req_type=frame.type, req_seq=frame.seq, error=C.E_PROTO_VERSION,
                              detail=self.cfg.wire_version))
            return
        err = m.request_error(frame)
        if err is not None:
            self._send(m.Nack(req_type=frame.type, req_seq=frame.seq, error=err.code, detail=err.detail))
            return
        msg = m.decode_message(frame)
        key = (frame.type, frame.seq, frame.payload)
        if key in self.replies:  # a retry: the same reply, no second effect (protocol.md "Retries")
            self._send(self.replies[key])
            return
        remember = frame.type not in (codes.MsgType.HELLO, codes.MsgType.PING, codes.MsgType.PARAM_GET,
                                      codes.MsgType.POS_FIX)
        self._remember = key if remember else None
        try:
            self._dispatch(frame, msg)
        finally:
            self._remember = None

    def _dispatch(self, frame, msg: m.Message) -> None:
        self.log.received.append(msg)
        self.last_host_rx = self.t_board
        ack = m.Ack(req_type=frame.type, req_seq=frame.seq)

        def nack(code, detail=0):
            self._send(m.Nack(req_type=frame.type, req_seq=frame.seq, error=code, detail=detail))

        if isinstance(msg, m.Hello):
            blob = self.policy_blob
            self._send(m.Info(
                req_type=frame.type, req_seq=frame.seq, proto_version=self.cfg.proto_version, fw_major=1,
                fw_minor=0, fw_patch=0, reset_reason=self.reset_reason, state=int(self.state),
                build_id=self.cfg.build_id, spec_id=self.cfg.spec_id,
                policy_hash=blob[24:32] if blob else bytes(8),
                policy_crc32=int.from_bytes(blob[-4:], "little") if blob else 0,
                policy_source=1 if blob else 0, n_layers=len(self.cfg.dims) - 1,
                dims=tuple(self.cfg.dims) + (0,) * (4 - len(self.cfg.dims)), baud=115200, telemetry_hz=100,
                accel_lsb_per_g=16384, gyro_lsb_per_dps_x10=1310, uptime_ms=int(self.t_board * 1000),
                max_policy_bytes=self.cfg.max_policy_bytes))
        elif isinstance(msg, (m.Ping,)):
            self._send(ack)
        elif isinstance(msg, m.PosFix):
            pass
        elif isinstance(msg, m.SetGait):
            if not (1000 <= msg.freq_mhz <= 5000):
                return nack(C.E_RANGE, 0)
            self.gait = [msg.freq_mhz / 1000, msg.amp_cdeg / 100, msg.bias_cdeg / 100]
            self._send(ack)
        elif isinstance(msg, m.SetAction):
            if self.trial is None or self.trial["mode"] != 1:
                return nack(C.E_STATE)
            self.trial["host_action"] = [v / 10000 for v in msg.action]
            self._send(ack)
        elif isinstance(msg, m.StartTrial):
            if self.trial is not None:
                return nack(C.E_STATE)
            if self.sensor_fault:
                return nack(C.E_SENSOR)
            if not 1000 <= msg.horizon_ms <= 120000:
                return nack(C.E_RANGE, 4)
            self._send(ack)
            self.state = codes.State.TRIAL
            self.last_end = 0
            self.trial = {"mode": msg.mode, "t_start": self.t_board, "horizon": msg.horizon_ms / 1000,
                          "cycle": 0, "next_cycle": self.t_board, "target": (msg.target_x_mm, msg.target_y_mm)}
            if msg.mode == 0:
                self.gait = [msg.freq_mhz / 1000, msg.amp_cdeg / 100, msg.bias_cdeg / 100]
            self._event(codes.EventCode.TRIAL_STARTED, msg.mode)
            self._decide(self.t_board)
        elif isinstance(msg, m.Stop):
            self._send(ack)
            if self.trial is not None:
                self._end(codes.EndReason.STOP_COMMAND)
        elif isinstance(msg, m.PolicyBegin):
            if self.trial is not None:
                return nack(C.E_STATE)
            if msg.size > self.cfg.max_policy_bytes:
                return nack(C.E_POLICY_TOO_LARGE)
            self.upload = {"size": msg.size, "crc": msg.crc32, "data": bytearray()}
            self._send(ack)
        elif isinstance(msg, m.PolicyChunk):
            up = self.upload
            if up is None:
                return nack(C.E_STATE)
            if msg.offset != len(up["data"]) or msg.offset + len(msg.data) > up["size"]:
                return nack(C.E_OFFSET, detail=len(up["data"]))
            up["data"] += msg.data
            self._send(ack)
        elif isinstance(msg, m.PolicyCommit):
            up, self.upload = self.upload, None
            if up is None:
                return nack(C.E_STATE)
            data = bytes(up["data"])
            if len(data) != up["size"]:
                return nack(C.E_POLICY_TRUNCATED)
            if data[:4] != b"PDFP":
                return nack(C.E_POLICY_MAGIC)
            stored = int.from_bytes(data[-4:], "little")
            if zlib.crc32(data[:-4]) != stored or zlib.crc32(data) != up["crc"]:
                return nack(C.E_POLICY_CRC)
            self.policy_blob = data
            self._send(ack)
        elif isinstance(msg, m.PolicyRevert):
            self.policy_blob = b""
            self._send(ack)
        else:
            nack(C.E_UNKNOWN_TYPE)


def raw_frame(type_: int, seq: int, payload: bytes = b"", ver: int = PROTOCOL_VERSION) -> bytes:
    return encode_frame(type_, seq, payload, ver=ver)
