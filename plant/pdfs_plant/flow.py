"""Flow perturbations of the paper's appendix D, as MuJoCo's medium velocity (`opt.wind`).

The paper (appendix D, "Additional perturbation experiments") tests the fish under
(i) lateral inflow oscillations from a wave-maker at 0.1-0.3 Hz, (ii) randomised inflow gusts
of +-20 % of the velocity and (iii) transient cross-flow from side-mounted jets. Here each is
a term of the medium velocity (tank frame, m/s) that MuJoCo's fluid model and the explicit
tail force both see, uniform over the fish (MuJoCo's `opt.wind` is one vector per model); a jet
may be a plume at a place in the tank, evaluated at the head's position. Every term is switchable; the random parts (the wave-maker's
phase, the gust sequence) come from a seeded NumPy generator.

Spec grammar (`FlowSpec.parse`), a comma-separated list of parts, in any order:

    spec    := "" | "none" | part ("," part)*
    part    := "inflow=" U
             | "lateral=" F [":" AMP]
             | "gust=" FRAC [":" PERIOD]
             | "jet=" T0 ":" DUR [":" SPEED [":" X0 ":" WIDTH]]

    inflow=U          mean current of U m/s flowing towards -x (head-on for a fish that starts
                      at yaw 0), U >= 0
    lateral=F[:AMP]   wave-maker: lateral (y) velocity AMP sin(2 pi F t + phase), F in Hz
                      (paper: 0.1-0.3), AMP in m/s (default 0.05), phase drawn from the seed
    gust=FRAC[:PERIOD] random gusts: the inflow speed times (1 + g(t)), g a smooth random
                      sequence bounded by +-FRAC (paper: 0.2); a new value every PERIOD s
                      (default 1.0), raised-cosine interpolation between them. Needs inflow.
    jet=T0:DUR[:SPEED] one cross-flow jet: lateral velocity SPEED m/s (default 0.15; negative =
                      towards -y) from T0 s for DUR s, raised-cosine ramps over the first and
                      last 20 % of DUR. May be repeated. With X0:WIDTH the jet is a plume
                      across the tank at x = X0 m (tank frame; the fish starts at x = 0 facing
                      +x), Gaussian in x with 1/e full width WIDTH m (a turbulent jet's
                      self-similar profile): the fish feels SPEED exp(-(2 (x - X0) / WIDTH)^2)
                      at its head's x. Without them it is uniform in space (a time window).

Times are simulated seconds since the plant's reset. Example:
`lateral=0.2,gust=0.2,jet=3:1.5,inflow=0.05`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FlowSpec", "FlowField", "FlowSpecError"]

LATERAL_AMP_DEFAULT = 0.05  # m/s; a wave-maker's lateral velocity, ~20-40 % of swimming speed
GUST_PERIOD_DEFAULT = 1.0  # s; one new gust value a second (paper: recovery within 0.4 s)
JET_SPEED_DEFAULT = 0.15  # m/s; a side jet comparable to the fish's own speed
JET_RAMP_FRACTION = 0.2  # of the jet's duration, at each end


class FlowSpecError(ValueError):
    """A flow spec string that does not follow the grammar; the message says what to fix."""


@dataclass(frozen=True)
class Jet:
    t0: float
    duration: float
    speed: float = JET_SPEED_DEFAULT
    x0: float | None = None  # plume centre, tank x (m); None: uniform in space
    width: float = 0.0  # plume 1/e full width (m)

    def profile(self, x: np.ndarray | None) -> np.ndarray | float:
        """The plume's share of SPEED at tank positions x (1 for a uniform jet)."""
        if self.x0 is None:
            return 1.0
        if x is None:
            raise ValueError("a jet plume (jet=T0:DUR:SPEED:X0:WIDTH) needs the fish's position")
        z = 2.0 * (np.asarray(x, dtype=float) - self.x0) / self.width
        return np.exp(-z * z)


@dataclass(frozen=True)
class FlowSpec:
    """Which perturbations are on, and their sizes. All off by default (still water)."""

    inflow: float = 0.0  # m/s towards -x
    lateral_hz: float | None = None  # None: no wave-maker
    lateral_amp: float = LATERAL_AMP_DEFAULT  # m/s
    gust_frac: float | None = None  # None: no gusts
    gust_period: float = GUST_PERIOD_DEFAULT  # s
    jets: tuple[Jet, ...] = field(default_factory=tuple)

    @property
    def is_still(self) -> bool:
        return self.inflow == 0.0 and self.lateral_hz is None and not self.jets

    @classmethod
    def parse(cls, text: str | None) -> "FlowSpec":
        if text is None:
            return cls()
        text = text.strip()
        if text == "" or text.lower() == "none":
            return cls()
        kw: dict = {}
        jets: list[Jet] = []
        seen: set[str] = set()
        for raw in text.split(","):
            part = raw.strip()
            if not part:
                raise FlowSpecError(f"empty part in flow spec {text!r}; remove the extra comma")
            key, sep, value = part.partition("=")
            key = key.strip().lower()
            if not sep or not value.strip():
                raise FlowSpecError(
                    f"flow part {part!r} has no value; write KEY=VALUE, e.g. lateral=0.2"
                )
            if key in seen and key != "jet":
                raise FlowSpecError(f"flow part {key!r} given twice in {text!r}; give it once")
            seen.add(key)
            nums = _numbers(part, value)
            if key == "inflow":
                _arity(part, nums, 1, 1)
                kw["inflow"] = _nonneg(part, nums[0], "the inflow speed (m/s)")
            elif key == "lateral":
                _arity(part, nums, 1, 2)
                kw["lateral_hz"] = _positive(part, nums[0], "the wave-maker frequency (Hz)")
                if len(nums) > 1:
                    kw["lateral_amp"] = _nonneg(part, nums[1], "the lateral amplitude (m/s)")
            elif key == "gust":
                _arity(part, nums, 1, 2)
                frac = _nonneg(part, nums[0], "the gust fraction")
                if frac >= 1.0:
                    raise FlowSpecError(
                        f"{part!r}: gust fraction {frac} would reverse the inflow; use a value "
                        "below 1 (the paper's gusts are 0.2 = +-20 %)"
                    )
                kw["gust_frac"] = frac
                if len(nums) > 1:
                    kw["gust_period"] = _positive(part, nums[1], "the gust period (s)")
            elif key == "jet":
                if len(nums) == 4:
                    raise FlowSpecError(f"{part!r}: a plume needs both X0 and WIDTH: "
                                        "jet=T0:DUR:SPEED:X0:WIDTH, e.g. jet=3:1.5:0.15:0.8:0.3")
                _arity(part, nums, 2, 5)
                t0 = _nonneg(part, nums[0], "the jet start time (s)")
                dur = _positive(part, nums[1], "the jet duration (s)")
                speed = nums[2] if len(nums) > 2 else JET_SPEED_DEFAULT
                if len(nums) == 5:
                    jets.append(Jet(t0, dur, speed, nums[3], _positive(part, nums[4], "the plume width (m)")))
                else:
                    jets.append(Jet(t0, dur, speed))
            else:
                raise FlowSpecError(
                    f"unknown flow part {key!r} in {text!r}; known: inflow=U, lateral=F[:AMP], "
                    "gust=FRAC[:PERIOD], jet=T0:DUR[:SPEED[:X0:WIDTH]]"
                )
        if "gust_frac" in kw and kw.get("inflow", 0.0) == 0.0:
            raise FlowSpecError(
                f"gust needs a mean inflow to modulate in {text!r}; add inflow=U (m/s), "
                "e.g. inflow=0.05,gust=0.2"
            )
        return cls(jets=tuple(jets), **kw)

    def to_string(self) -> str:
        """The canonical spec string (parses back to an equal FlowSpec)."""
        parts = []
        if self.inflow:
            parts.append(f"inflow={self.inflow:g}")
        if self.lateral_hz is not None:
            parts.append(f"lateral={self.lateral_hz:g}:{self.lateral_amp:g}")
        if self.gust_frac is not None:
            parts.append(f"gust={self.gust_frac:g}:{self.gust_period:g}")
        for j in self.jets:
            plume = "" if j.x0 is None else f":{j.x0:g}:{j.width:g}"
            parts.append(f"jet={j.t0:g}:{j.duration:g}:{j.speed:g}{plume}")
        return ",".join(parts) if parts else "none"


def _numbers(part: str, value: str) -> list[float]:
    out = []
    for tok in value.split(":"):
        try:
            x = float(tok)
        except ValueError:
            raise FlowSpecError(f"{part!r}: {tok!r} is not a number") from None
        if not math.isfinite(x):
            raise FlowSpecError(f"{part!r}: {tok!r} is not a finite number")
        out.append(x)
    return out


def _arity(part: str, nums: list[float], lo: int, hi: int) -> None:
    if not lo <= len(nums) <= hi:
        want = f"{lo}" if lo == hi else f"{lo} to {hi}"
        raise FlowSpecError(f"{part!r} takes {want} ':'-separated numbers, got {len(nums)}")


def _positive(part: str, x: float, what: str) -> float:
    if x <= 0:
        raise FlowSpecError(f"{part!r}: {what} must be > 0, got {x:g}")
    return x


def _nonneg(part: str, x: float, what: str) -> float:
    if x < 0:
        raise FlowSpecError(f"{part!r}: {what} must be >= 0, got {x:g}")
    return x


class FlowField:
    """The medium velocity of n independent fish (each its own random realisation).

    `velocity(t)` takes the fish's own times (n,) and returns (n, 2) world-frame velocities.
    Deterministic: the realisation is a pure function of each generator's stream; gust values
    are drawn in a fixed order (value k is always the k-th draw), independent of how often or
    in what chunks `velocity` is called.
    """

    _BLOCK = 64  # gust values drawn per extension

    def __init__(self, spec: FlowSpec, rngs: list[np.random.Generator]):
        self.spec = spec
        self.n = len(rngs)
        self._rngs = rngs
        # the wave-maker's phase, then the gust sequence, from each fish's stream
        self._lat_phase = np.array([r.uniform(0.0, 2.0 * math.pi) for r in rngs])
        self._gust = np.zeros((self.n, 0))
        if spec.gust_frac is not None:
            self._extend_gusts(2)

    def redraw(self, idx: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """A new realisation for fish idx from their new generators (the others keep theirs),
        drawn in the same order as a fresh FlowField: the phase, then the gust values."""
        frac = self.spec.gust_frac or 0.0
        have = self._gust.shape[1]
        for i, r in zip(np.asarray(idx).reshape(-1).tolist(), rngs):
            self._rngs[i] = r
            self._lat_phase[i] = r.uniform(0.0, 2.0 * math.pi)
            if have:
                self._gust[i] = r.uniform(-frac, frac, have)

    def _extend_gusts(self, need: int) -> None:
        have = self._gust.shape[1]
        if need <= have:
            return
        nblk = -(-(need - have) // self._BLOCK) * self._BLOCK
        frac = self.spec.gust_frac or 0.0
        new = np.stack([r.uniform(-frac, frac, nblk) for r in self._rngs])
        self._gust = np.concatenate([self._gust, new], axis=1)

    @property
    def needs_position(self) -> bool:
        return any(j.x0 is not None for j in self.spec.jets)

    def velocity(self, t: np.ndarray, idx: np.ndarray | None = None, x: np.ndarray | None = None) -> np.ndarray:
        """(n, 2) world velocities at the fish's times t (n,); x (n,): their tank x (m), needed
        only by jet plumes."""
        s = self.spec
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.shape[0], 2))
        if s.is_still and s.gust_frac is None:
            return out
        ix = np.arange(self.n) if idx is None else idx
        if s.inflow:
            speed = np.full(t.shape, s.inflow)
            if s.gust_frac is not None:
                k = np.floor(t / s.gust_period).astype(np.int64)
                self._extend_gusts(int(k.max()) + 2)
                frac = t / s.gust_period - k
                g0 = self._gust[ix, k]
                g1 = self._gust[ix, k + 1]
                wgt = 0.5 - 0.5 * np.cos(math.pi * frac)  # raised cosine: smooth, stays in range
                speed = speed * (1.0 + g0 + (g1 - g0) * wgt)
            out[:, 0] = -speed
        if s.lateral_hz is not None:
            out[:, 1] += s.lateral_amp * np.sin(2.0 * math.pi * s.lateral_hz * t + self._lat_phase[ix])
        for j in s.jets:
            out[:, 1] += j.speed * _window(t, j.t0, j.duration) * j.profile(x)
        return out


def _window(t: np.ndarray, t0: float, dur: float) -> np.ndarray:
    """1 inside [t0, t0+dur] with raised-cosine ramps over JET_RAMP_FRACTION*dur at each end."""
    ramp = JET_RAMP_FRACTION * dur
    x = t - t0
    w = np.where((x >= 0) & (x <= dur), 1.0, 0.0)
    up = (x >= 0) & (x < ramp)
    dn = (x > dur - ramp) & (x <= dur)
    w = np.where(up, 0.5 - 0.5 * np.cos(math.pi * x / ramp), w)
    w = np.where(dn, 0.5 - 0.5 * np.cos(math.pi * (dur - x) / ramp), w)
    return w


class FlowMix:
    """Per-fish flows: fish i lives in `specs[i]` (a FlowField per distinct spec, over its fish).

    The same interface as FlowField. Fish i's realisation is drawn from its own generator in
    the same order as in a FlowField of its spec alone, so it does not depend on which other
    fish, under which flows, share the batch.
    """

    def __init__(self, specs: list[FlowSpec], rngs: list[np.random.Generator]):
        if len(specs) != len(rngs):
            raise ValueError(f"{len(specs)} flow specs for {len(rngs)} fish; give one per fish")
        self.specs = list(specs)
        self.n = len(rngs)
        uniq: list[FlowSpec] = []
        for s in self.specs:
            if s not in uniq:
                uniq.append(s)
        self.group = np.array([uniq.index(s) for s in self.specs], dtype=np.int64)
        self.local = np.zeros(self.n, dtype=np.int64)
        self.members = []
        for g in range(len(uniq)):
            m = np.nonzero(self.group == g)[0]
            self.local[m] = np.arange(len(m))
            self.members.append(m)
        self.fields = [FlowField(s, [rngs[i] for i in m.tolist()]) for s, m in zip(uniq, self.members)]

    def redraw(self, idx: np.ndarray, rngs: list[np.random.Generator]) -> None:
        idx = np.asarray(idx).reshape(-1)
        for g, f in enumerate(self.fields):
            rows = np.nonzero(self.group[idx] == g)[0]
            if len(rows):
                f.redraw(self.local[idx[rows]], [rngs[r] for r in rows.tolist()])

    @property
    def needs_position(self) -> bool:
        return any(f.needs_position for f in self.fields)

    def velocity(self, t: np.ndarray, idx: np.ndarray | None = None, x: np.ndarray | None = None) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        ix = np.arange(self.n) if idx is None else np.asarray(idx)
        out = np.zeros((t.shape[0], 2))
        g_of = self.group[ix]
        for g, f in enumerate(self.fields):
            rows = np.nonzero(g_of == g)[0]
            if len(rows) == 0:
                continue
            xr = None if x is None or not f.needs_position else np.asarray(x)[rows]
            out[rows] = f.velocity(t[rows], self.local[ix[rows]], xr)
        return out


def per_fish_specs(flow, n: int) -> list[FlowSpec] | FlowSpec:
    """One FlowSpec for all n fish (a spec, a string or None), or a list of n specs when `flow`
    is a sequence: of length n, or shorter and then dealt out round-robin (fish i gets
    flow[i % len(flow)]). A list whose specs are all equal collapses to that one spec."""
    if flow is None or isinstance(flow, (str, FlowSpec)):
        return flow if isinstance(flow, FlowSpec) else FlowSpec.parse(flow)
    items = [f if isinstance(f, FlowSpec) else FlowSpec.parse(f) for f in flow]
    if not items:
        raise FlowSpecError("an empty list of flows; give at least one spec (\"\" for still water)")
    if len(items) > n:
        raise FlowSpecError(f"{len(items)} flows for {n} fish; give at most one per fish")
    specs = [items[i % len(items)] for i in range(n)]
    return specs[0] if all(s == specs[0] for s in specs) else specs
