"""A timed trial on the board (or the emulator) from Python: the library under `pdfs trial`.

    from pdfs_host.device import Device
    from pdfs_host.tracker import TrackerStream
    from pdfs_host.trial_session import TrialArgs, run_trial

    with Device.open(port) as dev, TrackerStream(url) as tracker:
        outcome = run_trial(dev, dev.connect(), tracker, TrialArgs(...), policy=None)

`run_trial` handshakes nothing itself (the caller connected); it records the firmware build id
and policy hash, waits for the first fix (the trial frame's origin) and converts the target
to the tank frame, starts the trial, relays every fix to the board as POS_FIX, logs every
frame and fix as it arrives, and ends at the board's TRIAL_ENDED (Ctrl-C or SIGTERM send
STOP first). `pdfs_host.metrics.summarize(read_log(path))` gives the summary of the log;
`trial(TrialArgs, tracker_url)` does all of it from a port, as `pdfs trial` does.

Arrival order: the board's frames are stamped by the device's reader thread as it reads
them, the tracker's fixes by the kernel as their datagrams arrive (tracker.py); the trial
relays each fix as soon as it reads it, and logs fixes and frames merged by those stamps,
taking only what is older than both the device's arrival horizon
(:class:`~pdfs_host.arrival.ArrivalOrder`) and the last read of the tracker socket. So the
log holds them in the order they reached this host even when the host falls behind, and
x_T (the last fix before the end event) is the last fix that arrived before it.
"""

from __future__ import annotations

import math
import queue
import signal
import sys
import time
from dataclasses import dataclass

from pdfs_core.spec import act_v1
from pdfs_host import __version__, emulator_registry
from pdfs_host.console import warn
from pdfs_host.errors import EXIT_USAGE, PdfsError
from pdfs_host.protocol import codes
from pdfs_host.protocol import messages as m
from pdfs_host.protocol.codes import EndReason, ErrorCode, EventCode, Flag, Mode, State
from pdfs_host.protocol.units import action_to_i16, gait_to_wire, pos_to_0p1mm, yaw_to_1e4rad

MODES = {"onboard": Mode.ONBOARD, "host": Mode.HOST, "open-loop": Mode.OPEN_LOOP}
DEFAULT_GAIT = act_v1.OFFSET[:2]   # the centre of act_v1: a = (0, 0)
FIRST_FIX_TIMEOUT_S = 5.0
SILENCE_TIMEOUT_S = 3.0            # no frame at all from the board for this long: it is gone
KEEPALIVE_S = 0.2                  # host traffic at least this often (board time and host time)
DRAIN_S = 0.3                      # keep logging this long after the trial ended
EXIT_TRIAL_ABORTED = 3            # the trial started and was aborted (pdfs trial's own exit status)


@dataclass
class TrialArgs:
    port: str
    log: str
    target: tuple[float, float]
    horizon_s: float
    mode: Mode
    gait: tuple[float, float]
    tracker: str | None
    json: bool


def parse_target(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) not in (1, 2) or not all(math.isfinite(v) for v in vals):
        raise PdfsError(f"--target {text!r} is not X or X,Y in metres", hint="e.g. --target 1.5 or --target 1.5,-0.3",
                        exit_code=EXIT_USAGE)
    return (vals[0], vals[1] if len(vals) == 2 else 0.0)


def parse_gait(text: str) -> tuple[float, float]:
    try:
        f, a = (float(p) for p in text.split(","))
    except ValueError:
        raise PdfsError(f"--gait {text!r} is not F,A", hint="frequency Hz and amplitude deg, e.g. --gait 2.5,25",
                        exit_code=EXIT_USAGE) from None
    if not (act_v1.F_MIN <= f <= act_v1.F_MAX and act_v1.A_MIN_DEG <= a <= act_v1.A_MAX_DEG):
        raise PdfsError(f"--gait {text!r} is outside the act_v1 ranges",
                        hint=f"frequency {act_v1.F_MIN:g}..{act_v1.F_MAX:g} Hz, "
                             f"amplitude {act_v1.A_MIN_DEG:g}..{act_v1.A_MAX_DEG:g} deg", exit_code=EXIT_USAGE)
    return f, a


def trial_to_tank(origin, target: tuple[float, float]) -> tuple[float, float]:
    """contracts.md 1: X ahead along the start heading, Y to its left, from the start pose."""
    c, s = math.cos(origin.yaw), math.sin(origin.yaw)
    return (origin.x + target[0] * c - target[1] * s, origin.y + target[0] * s + target[1] * c)


_START_HINTS = {
    ErrorCode.E_SENSOR: "a sensor is faulted on the board: check the IMU and power sensor wiring, then power-cycle it",
    ErrorCode.E_STATE: "a trial is still running or the board is in fault state: wait a second (the host timeout "
                       "ends an orphaned trial) or power-cycle the board",
    ErrorCode.E_RANGE: "target must be within +-2147 km and the horizon 1..120 s; the gait within act_v1",
}


def faulted_sensors(tel) -> str:
    """Which sensors the board reports faulted (the last TELEMETRY flags), in words."""
    if tel is None:
        return "no telemetry arrived yet to say which sensor"
    names = [name for flag, name in ((Flag.IMU_FAULT, "the IMU (MPU-6050)"), (Flag.POWER_FAULT, "the power sensor (INA219)"))
             if tel.flags & flag]
    return (" and ".join(names) + (" does" if len(names) == 1 else " do") + " not answer on I2C") if names else \
        "the last telemetry frame shows no sensor fault"


class _Terminate(Exception):
    """SIGTERM: treated like Ctrl-C (the fish is stopped, the log closed)."""


def resolve_tracker(port: str, tracker: str | None) -> str:
    from pdfs_host.tracker import parse_url

    if tracker:
        parse_url(tracker)  # a malformed URL fails before the port is touched
        return tracker
    entry = emulator_registry.lookup(port)
    if entry is None:
        raise PdfsError(f"no tracker stream known for {port}",
                        hint="pass --tracker udp://HOST:PORT, the address the tank's tracker bridge sends its fixes to")
    if not entry.get("tracker"):
        raise PdfsError(f"no tracker stream known for {port}: it is {entry.get('kind') or 'an emulator'} without a tank",
                        hint="pass --tracker udp://HOST:PORT, the address a tracker (or a test's fake one) sends fixes to")
    return entry["tracker"]


@dataclass
class Outcome:
    interrupted: bool = False
    failure: str | None = None
    hint: str | None = None


def run_trial(dev, info: m.Info, tracker, ta: TrialArgs, policy) -> Outcome:
    from pdfs_host.progress import Status
    from pdfs_host.recorder import Recorder
    from pdfs_host.trial_log import open_writer

    meta = {
        "pdfs_version": __version__,
        "argv": list(sys.argv),
        "args": {"port": ta.port, "log": ta.log, "target": list(ta.target), "horizon": ta.horizon_s,
                 "mode": ta.mode.name.lower().replace("_", "-"), "gait": list(ta.gait), "tracker": ta.tracker,
                 "json": ta.json},
        "port": ta.port, "tracker": tracker.url, "mode": ta.mode.name.lower().replace("_", "-"),
        "horizon_s": ta.horizon_s, "target_trial": list(ta.target),
        "gait": list(ta.gait) if ta.mode == Mode.OPEN_LOOP else None,
        "build_id": info.build_id, "fw_version": info.fw_version, "spec_id": info.spec_id,
        "policy_hash": info.policy_hash.hex(), "policy_crc32": f"{info.policy_crc32:08x}",
        "policy_source": codes.enum_name(codes.PolicySource, info.policy_source).lower(),
        "dims": list(info.dims[: info.n_layers + 1]), "baud": info.baud, "telemetry_hz": info.telemetry_hz,
        "accel_lsb_per_g": info.accel_lsb_per_g, "gyro_lsb_per_dps_x10": info.gyro_lsb_per_dps_x10,
        "reset_reason": codes.enum_name(codes.ResetReason, info.reset_reason).lower(),
        "emulator": info.is_emulator, "started_unix": time.time(),
    }
    if policy is not None:
        meta["host_policy"] = {"path": str(policy.path), "sha256": policy.sha256, "spec_id": policy.spec_id,
                               "checkpoint_sha256": policy.metadata.get("pdfs.checkpoint_sha256")}
    writer = open_writer(ta.log, meta)
    rec = Recorder(writer, clock=dev.clock)
    status = Status()
    q: queue.Queue = queue.Queue()       # (arrival stamp, "frame", (msg, seq))
    dev.add_listener(lambda msg, seq, t: q.put((t, "frame", (msg, seq))))
    rec.link(dev.stats.crc_errors, dev.stats.framing_errors, dev.stats.bad_messages)
    outcome = Outcome()
    st = _TrialState()
    handler = _FrameHandler(dev, rec, st, policy)

    old_term = signal.getsignal(signal.SIGTERM)
    old_int = signal.getsignal(signal.SIGINT)

    def on_term(signum, frame):
        raise _Terminate()

    try:
        signal.signal(signal.SIGTERM, on_term)
        # SIGINT stops the fish too, whatever this process inherited: a script's `pdfs trial
        # ... &` starts with SIGINT ignored (a shell without job control does that to its
        # background commands), and its Ctrl-C or `kill -INT` would leave the fish swimming
        # to the horizon
        signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread (tests)
        old_term = old_int = None
    end_meta: dict = {}
    range_note = trained_range_note(ta, info, policy)  # read now: no file reading once it swims
    try:
        try:
            origin = _wait_first_fix(dev, tracker, rec, q, st, tracker.url)
            target_tank = trial_to_tank(origin, ta.target)
            more = {"origin_tank": [origin.x, origin.y, origin.yaw], "target_tank": list(target_tank)}
            writer.update_meta(more)  # persisted now: a log cut short still has its target
            end_meta.update(more)
            _start(dev, rec, ta, target_tank, st)
            if range_note:  # once the board took the trial: a refused one says only why
                warn(range_note)
                rec.note(f"warning: {range_note}")
            _loop(dev, tracker, rec, q, st, ta, handler, status)
        except (KeyboardInterrupt, _Terminate):
            outcome.interrupted = True
            status.clear()
            rec.note("interrupted: sending STOP")
            _stop(dev, rec, q, st, tracker, handler)
        status.clear()
        _drain(dev, tracker, rec, q, st, DRAIN_S, handler)   # a late TRIAL_ENDED is classified too
        _pump(dev, tracker, rec, q, st, 0.0, handler, final=True)   # what was held for the horizon
        if st.reset_unexplained:
            _ask_reset_reason(dev, rec, st)
        if not outcome.interrupted:
            outcome.failure, outcome.hint = st.failure, st.hint
    except PdfsError as exc:
        # the link died or the board went silent: keep what was logged, say what happened
        status.clear()
        rec.note(f"error: {exc.message}")
        end_meta["error"] = exc.message
        try:
            if st.started and not st.ended and dev.error is None:
                _stop(dev, rec, q, st, tracker, handler)
        except PdfsError:
            pass
        try:
            _pump(dev, tracker, rec, q, st, 0.0, handler, final=True)   # what arrived until now
        except PdfsError:
            pass
        outcome.failure, outcome.hint = exc.message, exc.hint
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)
        board_link = None
        if dev.error is None:
            try:  # the board's own counters (its drops by kind, the errors it saw): INFO
                board_link = dev.board_counters(timeout=0.3)
            except PdfsError:
                pass  # a board that stopped answering: the host's counters still stand
        try:
            rec.link(dev.stats.crc_errors, dev.stats.framing_errors, dev.stats.bad_messages)
        finally:
            end_meta.update({"board_link": board_link})
            end_meta.update({"ended_unix": time.time(), "interrupted": outcome.interrupted,
                             "failure": outcome.failure, "link": dev.stats.to_dict(),
                             "tracker_bad_lines": tracker.bad_lines})
            writer.close(end_meta)
    return outcome


class _TrialState:
    def __init__(self) -> None:
        self.started = False
        self.ended = False
        self.start_sent_host_t: float | None = None
        self.start_board_t: float | None = None
        self.board_t: float | None = None
        self.last_tx_host_t = 0.0
        self.last_tx_board_t: float | None = None
        self.last_rx_host_t = time.monotonic()
        self.last_fix = None
        self.fixes = 0
        self.samples = 0
        self.failure: str | None = None
        self.hint: str | None = None
        self.saw_trial_started = False
        self.saw_trial_tel = False
        self.last_tel_seq: int | None = None
        self.reset_unexplained = False
        self.end_reason: int | None = None
        self.held: list = []       # queue items stamped at or after the last arrival horizon


def _relay(dev, st, fix) -> None:
    """Send a fix to the board as POS_FIX the moment it is read (it is logged in arrival
    order by _pump)."""
    st.last_fix = fix
    st.fixes += 1
    if dev.error is not None:
        return       # the link is gone (the caller reports it): the fix is logged, not sent
    age = int(min(65535, max(0, round((dev.clock() - fix.host_t) * 1000))))
    dev.send(m.PosFix(x_0p1mm=pos_to_0p1mm(fix.x), y_0p1mm=pos_to_0p1mm(fix.y),
                      yaw_1e4rad=yaw_to_1e4rad(fix.yaw), age_ms=age))
    st.last_tx_host_t = dev.clock()
    st.last_tx_board_t = st.board_t


def _pump(dev, tracker, rec, q, st, timeout: float, on_frame=None, final: bool = False) -> None:
    """Relay the fixes that arrived, and log them and the device frames queued in arrival
    order, waiting up to ``timeout`` for a frame. Only what arrived before the horizon is
    logged (nothing that arrived earlier can still be missing then); the rest waits for the
    next call (``final``: log everything there is)."""
    items = st.held
    if not items:
        try:
            items.append(q.get(timeout=timeout))
        except queue.Empty:
            pass
    horizon = dev.arrivals.horizon()      # before draining: every frame stamped earlier is queued
    while True:
        try:
            items.append(q.get_nowait())
        except queue.Empty:
            break
    read_at = tracker.clock()
    for fix in tracker.read(0.0):
        _relay(dev, st, fix)
        items.append((fix.host_t, "fix", fix))
    # kernel-stamped fixes: every datagram that arrived before read_at has been read;
    # stamped at the read: each is stamped before the clock below
    horizon = min(horizon, read_at if tracker.kernel_stamps else tracker.clock())
    if final:
        horizon = float("inf")
    items.sort(key=lambda it: it[0])                  # stable: a chunk's frames keep their order
    n = next((i for i, it in enumerate(items) if it[0] >= horizon), len(items))
    ready, st.held = items[:n], items[n:]
    for i, (stamp, kind, payload) in enumerate(ready):
        try:
            if kind == "fix":
                rec.fix(payload)
                continue
            msg, seq = payload
            row = rec.frame(msg, seq, stamp)
            st.last_rx_host_t = stamp
            if row is not None and "board_t" in row:
                st.board_t = row["board_t"]
            if isinstance(msg, m.Event) and msg.code == EventCode.TRIAL_STARTED:
                st.saw_trial_started = True
            if on_frame is not None:
                on_frame(msg, row)
        except BaseException:
            st.held[:0] = ready[i + 1:]      # not taken yet: the next call (STOP, drain) logs them
            raise
    if st.held and not final:
        time.sleep(0.0005)   # held behind the reader, still queueing a chunk: microseconds
    if dev.error is not None:
        raise dev.error


def _wait_first_fix(dev, tracker, rec, q, st, url: str):
    deadline = dev.clock() + FIRST_FIX_TIMEOUT_S
    while st.last_fix is None:
        if dev.clock() > deadline:
            raise PdfsError(f"no tracker fix arrived on {url} within {FIRST_FIX_TIMEOUT_S:g} s",
                            hint="check that the tracker bridge (or the emulator) sends `t x y yaw` lines to "
                                 "this address; pass --tracker udp://HOST:PORT")
        _pump(dev, tracker, rec, q, st, 0.01)
        _keepalive(dev, st)
    return st.last_fix


def _keepalive(dev, st) -> None:
    now = dev.clock()
    by_host = now - st.last_tx_host_t >= KEEPALIVE_S
    by_board = (st.board_t is not None and st.last_tx_board_t is not None
                and st.board_t - st.last_tx_board_t >= KEEPALIVE_S)
    if by_host or by_board:
        dev.send(m.Ping())
        st.last_tx_host_t = now
        st.last_tx_board_t = st.board_t


def _start(dev, rec, ta: TrialArgs, target_tank, st) -> None:
    f_mhz, a_cdeg, b_cdeg = gait_to_wire(ta.gait[0], ta.gait[1], 0.0)
    if ta.mode != Mode.OPEN_LOOP:
        f_mhz = a_cdeg = b_cdeg = 0
    tx, ty = (int(round(v * 1000)) for v in target_tank)
    if not all(-(2**31) <= v < 2**31 for v in (tx, ty)):
        raise PdfsError(f"target {ta.target} is too far away", hint="targets are metres in the tank", exit_code=EXIT_USAGE)
    msg = m.StartTrial(mode=int(ta.mode), flags=0, target_x_mm=tx, target_y_mm=ty,
                       horizon_ms=int(round(ta.horizon_s * 1000)), freq_mhz=f_mhz, amp_cdeg=a_cdeg,
                       bias_cdeg=b_cdeg)
    rec.note(f"START_TRIAL mode={ta.mode.name.lower()} target_tank_mm={tx},{ty} "
             f"horizon_ms={msg.horizon_ms}")
    st.start_sent_host_t = dev.clock()
    try:
        dev.request(msg, timeout=0.5, retries=2, nack_hint=None,
                    on_retry_nack=lambda n: n.error == ErrorCode.E_STATE and st.saw_trial_started)
    except PdfsError as exc:
        code = getattr(exc, "code", None)
        if code is not None and code in _START_HINTS:
            exc.hint = _START_HINTS[ErrorCode(code)]
        if code == ErrorCode.E_SENSOR:
            deadline = time.monotonic() + 1.0  # the flags come with the next telemetry frame
            while dev.last_telemetry is None and time.monotonic() < deadline:
                time.sleep(0.01)
            exc.message = f"{exc.message}: {faulted_sensors(dev.last_telemetry)}"
        raise
    st.started = True
    st.last_tx_host_t = dev.clock()


class _FrameHandler:
    """What the trial does with each logged device frame: follow the trial's state, classify
    how it ended, and in host mode answer each CYCLE with the ONNX policy's SET_ACTION."""

    def __init__(self, dev, rec, st, policy) -> None:
        self.dev, self.rec, self.st, self.policy = dev, rec, st, policy

    def _classify(self, value: int) -> None:
        st = self.st
        st.end_reason = value
        reason = codes.enum_name(EndReason, value)
        if value == EndReason.HOST_TIMEOUT:
            st.failure = "the board ended the trial: no host traffic for host_timeout_ms (HOST_TIMEOUT failsafe)"
            st.hint = "the host or the link stalled; check the cable and the machine's load"
        elif value in (EndReason.IMU_FAULT, EndReason.POWER_FAULT):
            which = "IMU (MPU-6050)" if value == EndReason.IMU_FAULT else "power sensor (INA219)"
            st.failure = f"the trial ended early: the {which} stopped answering ({reason})"
            st.hint = "check the sensor's wiring and power-cycle the board; the log is complete up to the fault"
        elif value not in (EndReason.HORIZON, EndReason.STOP_COMMAND):
            st.failure = f"the trial ended with reason {reason}"

    def _reset(self, why: str | None) -> None:
        st = self.st
        st.reset_unexplained = why is None
        why = why or "its BOOT frame was lost"
        st.ended = True
        st.end_reason = -1
        st.failure = f"the board reset during the trial ({why})"
        st.hint = "the log is intact up to the reset; check the power supply (brown-out) or the watchdog"

    def __call__(self, msg, row) -> None:
        st = self.st
        if isinstance(msg, m.Telemetry):
            st.samples += 1
            reset = st.last_tel_seq is not None and msg.tel_seq <= st.last_tel_seq
            st.last_tel_seq = msg.tel_seq
            if st.started and reset and st.end_reason is None and not st.ended:
                self._reset(None)
            elif st.started:
                if msg.state == State.TRIAL:
                    st.saw_trial_tel = True
                    if st.start_board_t is None:      # the TRIAL_STARTED event was lost
                        st.start_board_t = row["board_t"]
                elif st.saw_trial_tel and not st.ended:
                    # the trial is over even if its TRIAL_ENDED frame was lost: the flags say why
                    st.ended = True
                    end = codes.flags_end(msg.flags)
                    if end is not None:
                        self._classify(end)
                    elif msg.flags & Flag.HOST_TIMEOUT:
                        self._classify(EndReason.HOST_TIMEOUT)
                    elif msg.flags & Flag.IMU_FAULT:
                        self._classify(EndReason.IMU_FAULT)
                    elif msg.flags & Flag.POWER_FAULT:
                        self._classify(EndReason.POWER_FAULT)
        elif isinstance(msg, m.Event):
            if msg.code == EventCode.TRIAL_STARTED and st.started and st.start_board_t is None:
                st.start_board_t = row["board_t"]
            elif msg.code == EventCode.TRIAL_ENDED and st.started and st.end_reason is None:
                st.ended = True
                self._classify(msg.value)
            elif msg.code == EventCode.BOOT and st.started and st.end_reason is None:
                self._reset(f"reset reason {codes.enum_name(codes.ResetReason, msg.value).lower()}")
            elif msg.code == EventCode.SENSOR_FAULT:
                self.rec.note(f"sensor fault reported: {'IMU' if msg.value == 0 else 'power sensor'}")
        elif isinstance(msg, m.Cycle) and self.policy is not None and st.started and not st.ended:
            a = self.policy.act(msg.obs)
            act = tuple(action_to_i16(float(v)) for v in a)
            try:
                self.dev.request(m.SetAction(action=act), timeout=0.2, retries=1)
            except PdfsError as exc:
                if getattr(exc, "code", None) != ErrorCode.E_STATE:  # E_STATE: the trial just ended
                    self.rec.note(f"SET_ACTION failed: {exc.message}")
            st.last_tx_host_t = self.dev.clock()
            st.last_tx_board_t = st.board_t


def _ask_reset_reason(dev, rec, st) -> None:
    """The board reset but its BOOT frame was lost: its INFO says why."""
    try:
        info = dev.request(m.Hello(), timeout=0.3, retries=3)
    except PdfsError:
        return
    reason = codes.enum_name(codes.ResetReason, info.reset_reason).lower()
    rec.note(f"reset reason from INFO: {reason}")
    st.failure = f"the board reset during the trial (reset reason {reason}; its BOOT frame was lost)"
    st.reset_unexplained = False


def _loop(dev, tracker, rec, q, st, ta: TrialArgs, on_frame, status) -> None:
    horizon = ta.horizon_s
    host_deadline = dev.clock() + horizon + 15.0   # backstop only: the board ends the trial
    last_link = dev.clock()

    while not st.ended:
        _pump(dev, tracker, rec, q, st, 0.005, on_frame)
        _keepalive(dev, st)
        now = dev.clock()
        if now - last_link >= 1.0:
            rec.link(dev.stats.crc_errors, dev.stats.framing_errors, dev.stats.bad_messages)
            last_link = now
        if now - st.last_rx_host_t > SILENCE_TIMEOUT_S:
            raise PdfsError(f"the board on {ta.port} went silent for {SILENCE_TIMEOUT_S:g} s during the trial",
                            hint="it may have lost power or hung; the log is complete up to the silence")
        if now > host_deadline:
            rec.note("the board did not end the trial at its horizon: sending STOP")
            _stop(dev, rec, q, st, tracker, on_frame)
            st.failure = "the board did not end the trial at its horizon"
            st.hint = "the firmware's trial timer did not fire; check the firmware build"
            break
        if st.start_board_t is not None and st.board_t is not None:
            elapsed = st.board_t - st.start_board_t
            dist = ""
            if st.last_fix is not None and "origin_tank" in rec.writer.meta:
                o = rec.writer.meta["origin_tank"]
                dist = f" | dist {math.hypot(st.last_fix.x - o[0], st.last_fix.y - o[1]):.2f} m"
            status.show(f"trial {min(elapsed, horizon):5.1f}/{horizon:g} s | samples {st.samples} | "
                        f"lost {dev.stats.lost_frames} | corrupted {dev.stats.corrupted_frames} | "
                        f"fixes {st.fixes}{dist}")


def _stop(dev, rec, q, st, tracker, on_frame=None) -> None:
    try:
        dev.request(m.Stop(reason=codes.StopReason.USER), timeout=0.3, retries=5)
        rec.note("STOP acknowledged")
    except PdfsError as exc:
        rec.note(f"STOP not acknowledged: {exc.message}")
        raise
    deadline = dev.clock() + 2.0
    while not st.ended and dev.clock() < deadline:
        _pump(dev, tracker, rec, q, st, 0.01, on_frame)
    st.ended = True


def _drain(dev, tracker, rec, q, st, seconds: float, on_frame=None) -> None:
    deadline = dev.clock() + seconds
    while dev.clock() < deadline:
        _pump(dev, tracker, rec, q, st, 0.01, on_frame)


@dataclass
class TrialResult:
    outcome: Outcome
    summary: dict | None
    """the log's summary (pdfs_host.metrics.summarize, plus "log"); None when no trial made it
    into the log (it failed or was interrupted before the start: outcome says why)"""
    log_error: PdfsError | None = None
    """why the log has no summary, when summary is None"""


def trained_range_note(ta: TrialArgs, info: m.Info, policy=None) -> str | None:
    """One line when the trial's target or horizon lies outside what its policy was trained for
    (the manifest's `trained_tasks`: the board's policy found by its hash, pdfs_host.policy_registry,
    or the manifest beside the host policy's .onnx that lists it); None when inside, open-loop, or
    unknown."""
    from pdfs_core.spec.trained_tasks import outside
    from pdfs_host import policy_registry

    if ta.mode == Mode.OPEN_LOOP:
        return None
    if policy is not None:
        doc = policy_registry.manifest_beside(policy.path, policy.sha256)
        which = f"the host policy {policy.path}"
    else:
        doc = policy_registry.lookup(info.policy_hash.hex())
        which = f"the board's policy {info.policy_hash.hex()}"
    tasks = doc.get("trained_tasks") if isinstance(doc, dict) else None
    what = outside(ta.target, ta.horizon_s, tasks) if isinstance(tasks, dict) else []
    if not what:
        return None
    return f"{'; '.join(what)}: outside what {which} was trained for; expect a larger e_pos than docs/results.md's"


def trial(ta: TrialArgs, tracker_url: str, *, device=None) -> TrialResult:
    """One whole trial from a port: open it (or use `device`), connect, check a host policy
    against the board, bind the tracker stream, run and log the trial, summarize the log."""
    from pdfs_host.device import Device
    from pdfs_host.metrics import summarize
    from pdfs_host.tracker import TrackerStream
    from pdfs_host.trial_log import read_log

    policy = None
    if ta.mode == Mode.HOST:
        from pdfs_host.host_policy import HostPolicy
        policy = HostPolicy()
    dev = device if device is not None else Device.open(ta.port)
    try:
        info = dev.connect()
        dims = tuple(info.dims[: info.n_layers + 1])
        if policy is not None:
            policy.check_board(info.spec_id, dims)
        with TrackerStream(tracker_url) as tracker:
            outcome = run_trial(dev, info, tracker, ta, policy)
    finally:
        if device is None:
            dev.close()
    try:
        summary = summarize(read_log(ta.log))
    except PdfsError as exc:
        return TrialResult(outcome, None, exc)
    summary["log"] = ta.log
    return TrialResult(outcome, summary)
