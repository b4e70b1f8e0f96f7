"""Fault injection of the emulator: the `--faults SPEC` grammar, the seeded byte-level link
faults and the timed events (link stall, sensor failure, board reset, main-loop stall).

The grammar is SPEC_HELP below (also shown by `pdfs emulate --help`).

Timed events are armed at every trial start and fire at most once per trial, only while
that trial is still running (a trial that ended or was reset before T does not see them);
restoring a device after D happens even if the trial has ended by then.

Every fault is drawn from its own random stream derived from the one seed
(`numpy.random.default_rng([seed, stream_id])`), so adding one fault never changes the
draws of another, and the same seed gives the same faults. Every injected fault is
counted (:class:`FaultCounts`); the runner reports the counts on stderr, at exit and in its
status file. `damaged_frames_tx` counts the frames the host receives damaged (its decoder
must count each one as a CRC or framing error): the board's output stream after the faults
is split at 0x00 delimiters, and every non-empty piece that is not byte-for-byte one of the
frames the board sent counts once (merges, splits and truncations included).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from pdfs_host.errors import PdfsError

# Random stream ids: fixed forever, so that seeds keep meaning the same faults.
_STREAM = {
    ("corrupt", "rx"): 1, ("corrupt", "tx"): 2,
    ("drop", "rx"): 3, ("drop", "tx"): 4,
    ("corrupt_value", "rx"): 5, ("corrupt_value", "tx"): 6,
}

RATE_KEYS = ("corrupt", "drop")
DIRECTIONS = ("rx", "tx")

# timed kinds -> (needs a duration, allows a duration)
TIMED_KINDS = {
    "stall": (True, True),
    "imu_fail": (False, True),
    "imu_hang": (False, True),
    "power_fail": (False, True),
    "power_hang": (False, True),
    "reset": (False, False),
    "brownout": (False, False),
    "fw_stall": (True, True),
    "cpu_fault": (False, False),
}

SPEC_HELP = """\
SPEC is a comma list of items (no spaces needed; spaces are ignored):

    rates, probability per byte (0 <= R < 1), in both directions unless suffixed:
      corrupt=R          a byte is replaced by a different random byte (XOR with 1..255)
      drop=R             a byte vanishes from the line
      corrupt_rx=R, drop_rx=R    host -> board only
      corrupt_tx=R, drop_tx=R    board -> host only
      a rate may carry a window in trial time: corrupt=1e-3@2:5 (from 2 s for 5 s);
      without one it is active all the time, also outside trials.

    timed events, T = seconds of trial time (from the trial's START_TRIAL), D = seconds:
      stall=T:D          the link stops for D s: board -> host bytes are lost,
                         host -> board bytes wait (the host's OS buffer) and follow after
      imu_fail=T[:D]     the MPU-6050 stops answering (NACKs its address) from T, for D s
                         (no D: for the rest of this emulator run)
      imu_hang=T[:D]     the MPU-6050 holds the bus (every I2C wait runs into its timeout)
      power_fail=T[:D]   the same for the power sensor (INA219)
      power_hang=T[:D]
      reset=T            board reset, reset reason 3 (external pin)
      brownout=T         board reset, reset reason 4 (brown-out)
      fw_stall=T:D       the firmware's main loop stalls for D s (interrupts keep running):
                         the watchdog must reset the board
      cpu_fault=T        the firmware takes a HardFault: the fault record survives the reset
                         that follows, reset reason 6, a FAULT event, HEALTH holds the record
      Timed events are armed at every trial start and fire at most once per trial, while
      that trial runs.

    seeded by --seed (one random stream per fault kind); every injection is counted.
"""


@dataclass(frozen=True)
class RateFault:
    kind: str          # "corrupt" | "drop"
    direction: str     # "rx" (host -> board) | "tx" (board -> host)
    rate: float
    window: tuple[float, float] | None = None  # (start, duration) in trial seconds

    def active(self, trial_time: float | None) -> bool:
        if self.window is None:
            return True
        if trial_time is None:
            return False
        start, dur = self.window
        return start <= trial_time < start + dur


@dataclass(frozen=True)
class TimedFault:
    kind: str
    at: float                 # trial seconds
    duration: float | None    # seconds, or None


@dataclass(frozen=True)
class FaultSpec:
    rates: tuple[RateFault, ...] = ()
    timed: tuple[TimedFault, ...] = ()
    text: str = ""

    @property
    def empty(self) -> bool:
        return not self.rates and not self.timed

    @classmethod
    def parse(cls, text: str | None) -> "FaultSpec":
        """Parses SPEC (see the module docstring); raises PdfsError naming the bad item."""
        if text is None or not text.strip():
            return cls()
        rates: dict[tuple[str, str], RateFault] = {}
        timed: list[TimedFault] = []
        for raw in text.split(","):
            item = raw.strip().replace(" ", "")
            if not item:
                continue
            if "=" not in item:
                raise _spec_error(item, "expected NAME=VALUE")
            name, value = item.split("=", 1)
            name = name.lower()
            base, _, suffix = name.partition("_")
            if base in RATE_KEYS and suffix in ("", "rx", "tx"):
                rate_text, window = value, None
                if "@" in value:
                    rate_text, wtext = value.split("@", 1)
                    t0, d = _parse_times(item, wtext, need_duration=True, allow_duration=True)
                    window = (t0, d)
                rate = _parse_float(item, rate_text)
                if not 0.0 <= rate < 1.0:
                    raise _spec_error(item, f"rate {rate_text} must be a probability per byte in [0, 1)")
                for direction in ((suffix,) if suffix else DIRECTIONS):
                    key = (base, direction)
                    if key in rates:
                        raise _spec_error(item, f"{base} {direction} given twice")
                    rates[key] = RateFault(base, direction, rate, window)
                continue
            if name in TIMED_KINDS:
                need, allow = TIMED_KINDS[name]
                at, dur = _parse_times(item, value, need_duration=need, allow_duration=allow)
                timed.append(TimedFault(name, at, dur))
                continue
            known = sorted({*RATE_KEYS, *(f"{k}_{d}" for k in RATE_KEYS for d in DIRECTIONS), *TIMED_KINDS})
            raise _spec_error(item, f"unknown fault '{name}'; known: {', '.join(known)}")
        ordered = tuple(rates[k] for k in sorted(rates))
        timed.sort(key=lambda f: (f.at, f.kind))
        return cls(rates=tuple(r for r in ordered if r.rate > 0.0), timed=tuple(timed), text=text.strip())

    def describe(self) -> str:
        parts = []
        for r in self.rates:
            w = "" if r.window is None else f" during trial {r.window[0]:g}..{r.window[0] + r.window[1]:g} s"
            parts.append(f"{r.kind} {r.direction} {r.rate:g}/byte{w}")
        for t in self.timed:
            d = "" if t.duration is None else f" for {t.duration:g} s"
            parts.append(f"{t.kind} at trial {t.at:g} s{d}")
        return "; ".join(parts) if parts else "none"


def _spec_error(item: str, why: str) -> PdfsError:
    return PdfsError(f"bad --faults item '{item}': {why}", hint="see `pdfs emulate --help` for the SPEC grammar")


def _parse_float(item: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _spec_error(item, f"'{text}' is not a number") from None
    if not math.isfinite(v):
        raise _spec_error(item, f"'{text}' is not finite")
    return v


def _parse_times(item: str, text: str, *, need_duration: bool, allow_duration: bool) -> tuple[float, float | None]:
    parts = text.split(":")
    if len(parts) > 2 or (len(parts) == 2 and not allow_duration):
        form = "T:D" if need_duration else ("T[:D]" if allow_duration else "T")
        raise _spec_error(item, f"expected {form} (seconds of trial time)")
    if need_duration and len(parts) != 2:
        raise _spec_error(item, "expected T:D (start and duration, seconds of trial time)")
    at = _parse_float(item, parts[0])
    if at < 0:
        raise _spec_error(item, f"time {parts[0]} must be >= 0")
    dur = None
    if len(parts) == 2:
        dur = _parse_float(item, parts[1])
        if dur <= 0:
            raise _spec_error(item, f"duration {parts[1]} must be > 0")
    return at, dur


@dataclass
class FaultCounts:
    """What was injected, by kind. Every field is reported."""

    corrupted_bytes_rx: int = 0
    corrupted_bytes_tx: int = 0
    dropped_bytes_rx: int = 0
    dropped_bytes_tx: int = 0
    damaged_frames_rx: int = 0     # non-empty host -> board frames that arrived damaged
    damaged_frames_tx: int = 0     # non-empty board -> host frames that arrived damaged
    stalls: int = 0
    stall_lost_bytes_tx: int = 0
    stall_held_bytes_rx: int = 0
    device_faults: int = 0
    device_restores: int = 0
    resets: int = 0
    fw_stalls: int = 0
    events: list = field(default_factory=list)   # (virtual_s, trial_s, kind, detail)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["events"] = [list(e) for e in self.events]
        return d

    def summary(self) -> str:
        d = self.as_dict()
        d.pop("events")
        return " ".join(f"{k}={v}" for k, v in d.items())


class _Geometric:
    """Positions of rare per-byte events in a byte stream, O(events) per call."""

    def __init__(self, rate: float, rng: np.random.Generator) -> None:
        self.rate = rate
        self.rng = rng
        self._gap = int(rng.geometric(rate)) - 1 if rate > 0 else -1  # bytes before the next event

    def positions(self, n: int) -> list[int]:
        if self.rate <= 0:
            return []
        out = []
        pos = self._gap
        while pos < n:
            out.append(pos)
            pos += int(self.rng.geometric(self.rate))
        self._gap = pos - n
        return out


class _DamageCounter:
    """Counts the non-empty frames of an output stream that are not one of the input frames.

    Fed both streams as they go (input = what the sender produced, output = what reached
    the receiver after faults). Only needed while faults can alter a stream.
    """

    def __init__(self, memory: int = 512) -> None:
        self._in_buf = bytearray()
        self._out_buf = bytearray()
        self._sent: collections.Counter[bytes] = collections.Counter()
        self._order: collections.deque[bytes] = collections.deque()
        self._memory = memory
        self.damaged = 0

    def feed(self, sent: bytes, delivered: bytes) -> None:
        for frame in _split(self._in_buf, sent):
            self._sent[frame] += 1
            self._order.append(frame)
            if len(self._order) > self._memory:
                old = self._order.popleft()
                self._sent[old] -= 1
                if self._sent[old] <= 0:
                    del self._sent[old]
        for frame in _split(self._out_buf, delivered):
            if not frame:
                continue
            if self._sent.get(frame, 0) > 0:
                self._sent[frame] -= 1
            else:
                self.damaged += 1


def _split(buf: bytearray, data: bytes) -> Iterable[bytes]:
    start = 0
    while True:
        idx = data.find(b"\x00", start)
        if idx < 0:
            buf += data[start:]
            return
        frame = bytes(buf) + data[start:idx]
        buf.clear()
        yield frame
        start = idx + 1


class LinkFaults:
    """Applies the byte-level faults of a FaultSpec to the two directions of the UART line."""

    def __init__(self, spec: FaultSpec, seed: int, counts: FaultCounts | None = None) -> None:
        self.spec = spec
        self.counts = counts if counts is not None else FaultCounts()
        self._rates: dict[tuple[str, str], tuple[RateFault, _Geometric]] = {}
        self._values: dict[str, np.random.Generator] = {}
        for r in spec.rates:
            rng = np.random.default_rng([seed, _STREAM[(r.kind, r.direction)]])
            self._rates[(r.kind, r.direction)] = (r, _Geometric(r.rate, rng))
        for d in DIRECTIONS:
            self._values[d] = np.random.default_rng([seed, _STREAM[("corrupt_value", d)]])
        self.stalled = False
        self._damage = {d: _DamageCounter() for d in DIRECTIONS}
        self._alters = {d: any(k[1] == d for k in self._rates) for d in DIRECTIONS}
        self._alters["tx"] = self._alters["tx"] or any(t.kind == "stall" for t in spec.timed)

    def alters(self, direction: str) -> bool:
        """Whether any fault may change the bytes sent in `direction` (else `process` returns
        them as they are and counts nothing)."""
        return self._alters[direction]

    def process(self, direction: str, data: bytes, trial_time: float | None) -> bytes:
        """The bytes that reach the other end of the line for `data` sent in `direction`."""
        if not data or not self._alters[direction]:
            return data
        out = bytearray(data)
        removed: set[int] = set()
        if direction == "tx" and self.stalled:
            self.counts.stall_lost_bytes_tx += len(data)
            out = bytearray()
        else:
            corrupt = self._rates.get(("corrupt", direction))
            if corrupt is not None:
                pos = corrupt[1].positions(len(data))
                if pos and corrupt[0].active(trial_time):
                    values = self._values[direction].integers(1, 256, size=len(pos))
                    for p, v in zip(pos, values):
                        out[p] ^= int(v)
                    self._count(f"corrupted_bytes_{direction}", len(pos))
            drop = self._rates.get(("drop", direction))
            if drop is not None:
                pos = drop[1].positions(len(data))
                if pos and drop[0].active(trial_time):
                    removed.update(pos)
                    self._count(f"dropped_bytes_{direction}", len(pos))
            if removed:
                out = bytearray(b for i, b in enumerate(out) if i not in removed)
        delivered = bytes(out)
        dmg = self._damage[direction]
        before = dmg.damaged
        dmg.feed(data, delivered)
        if dmg.damaged != before:
            self._count(f"damaged_frames_{direction}", dmg.damaged - before)
        return delivered

    def _count(self, name: str, n: int) -> None:
        setattr(self.counts, name, getattr(self.counts, name) + n)


@dataclass
class _Pending:
    fault: TimedFault
    fired: bool = False


class TimedFaults:
    """The timed events of a FaultSpec, armed at each trial start.

    `due(trial_time)` returns the events whose time has come in the current trial;
    `restores(virtual_s)` the device restorations that are due (absolute virtual time).
    """

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self._pending: list[_Pending] = []
        self._restores: list[tuple[float, str]] = []   # (virtual_s, kind)
        self._stall_until: float | None = None

    def arm(self) -> None:
        self._pending = [_Pending(f) for f in self.spec.timed]

    def disarm(self) -> None:
        self._pending = []

    def due(self, trial_time: float) -> list[TimedFault]:
        out = []
        for p in self._pending:
            if not p.fired and trial_time >= p.fault.at:
                p.fired = True
                out.append(p.fault)
        return out

    def schedule_restore(self, at_virtual_s: float, kind: str) -> None:
        self._restores.append((at_virtual_s, kind))
        self._restores.sort()

    def restores(self, virtual_s: float) -> list[str]:
        out = []
        while self._restores and self._restores[0][0] <= virtual_s:
            out.append(self._restores.pop(0)[1])
        return out

    @property
    def next_due_in(self) -> float | None:
        """Seconds of trial time of the next pending event (None if none)."""
        times = [p.fault.at for p in self._pending if not p.fired]
        return min(times) if times else None
