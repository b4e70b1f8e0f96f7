"""The plant's stepping loop and explicit force model in C (`csrc/plant_step.c`), via ctypes.

`CLink(engine)` binds one `_Engine` (engine.py) to the C kernel: the kernel reads and writes the
engine's own NumPy arrays (state, sensors, energy, running sums, applied forces, the tail
force's lag and wake states) and steps one mjData per fish with MuJoCo's C API, so one call
runs every physics step of a `step()` for every fish, on `nthread` threads, outside Python.
The Python engine (backend "python") is the oracle it is tested against
(tests/plant/test_plant_cbackend.py).

Build: on first use, with the system C compiler (`$CC`, else `cc`, `gcc`, `clang`), against the
headers and the libmujoco that ship in the installed `mujoco` package:
`-O2 -fno-fast-math -ffp-contract=off -fno-math-errno -fPIC -shared -pthread` (no fast-math, no
FMA contraction: each double operation is one IEEE operation in source order; no -march=native:
the same bits on every x86-64, and a cache entry valid on any CPU). The library goes into a
cache folder keyed by the source hash, the flags, the compiler's version and MuJoCo's version
and path (`$PDFS_CACHE_DIR`, else `$XDG_CACHE_HOME/pdfs`, else `~/.cache/pdfs`; the same root
as the PPO kernel, `ppo/ckernel.py`), `plant_step/<key>/plant_step.so`. `load()` raises
`PlantBackendUnavailable` with the reason when there is no compiler, no MuJoCo headers or the
build fails; the plant then logs one warning and runs the Python engine (engine.py).
"""

from __future__ import annotations

import ctypes
import math
import os
import platform
import threading
from pathlib import Path

import mujoco
import numpy as np

from pdfs_core import cbuild

__all__ = ["PlantBackendUnavailable", "CLink", "load", "build", "library_path"]

SOURCE = Path(__file__).resolve().parent / "csrc" / "plant_step.c"
ABI = 3
FLAGS = ["-O2", "-fno-fast-math", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared", "-pthread"]
ERRORS = {-1: "a gust table is shorter than the times stepped (FlowField._extend_gusts was not called)"}

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_lib_path: Path | None = None


class PlantBackendUnavailable(RuntimeError):
    """The C plant kernel cannot be built or loaded here (the message says why)."""


def cache_root() -> Path:
    return cbuild.cache_root()


def _mujoco_paths() -> tuple[Path, Path]:
    """(include folder, libmujoco) of the installed mujoco package: the library the bindings
    themselves load, so the kernel and the bindings share one MuJoCo."""
    pkg = Path(mujoco.__file__).resolve().parent
    inc = pkg / "include"
    libs = sorted(pkg.glob("libmujoco.so*"))
    if not (inc / "mujoco" / "mujoco.h").is_file() or not libs:
        raise PlantBackendUnavailable(f"the mujoco package at {pkg} has no include/mujoco/mujoco.h or libmujoco.so")
    return inc, libs[-1]


def build(root: Path | None = None) -> Path:
    """The cached shared library (under `root`, default cache_root()), compiled if missing.
    Raises PlantBackendUnavailable."""
    cc = cbuild.compiler(PlantBackendUnavailable)
    inc, libmj = _mujoco_paths()
    return cbuild.build_cached("plant_step", SOURCE, cc, [*FLAGS, f"-I{inc}"],
                               [mujoco.__version__.encode(), str(libmj).encode(), platform.machine().encode()],
                               [str(libmj), f"-Wl,-rpath,{libmj.parent}", "-lm"], PlantBackendUnavailable, root)


_fp = ctypes.c_void_p
_d = ctypes.c_double
_i = ctypes.c_int32


class _Flow(ctypes.Structure):
    """plant_flow (plant_step.c)."""
    _fields_ = [("inflow", _d), ("lat_hz", _d), ("lat_amp", _d), ("lat_phase", _d), ("gust_frac", _d),
                ("gust_period", _d), ("active", _i), ("has_lat", _i), ("has_gust", _i), ("plume", _i),
                ("njet", _i), ("pad_", _i), ("gust", _fp), ("ngust", ctypes.c_int64), ("jets", _fp)]


class _Ctx(ctypes.Structure):
    """plant_ctx (plant_step.c)."""
    _fields_ = ([(k, _i) for k in ("n", "nstate", "nsens", "nbody", "K", "still", "plume", "pad_")]
                + [(k, _d) for k in ("dt", "pw_c", "pw_inv_c", "pw_inv_eta_g", "pw_p_idle_servo", "pw_k_friction",
                                     "pw_inv_eta_bec", "pw_p_idle", "pw_p_max")]
                + [("ma", _d * 4), ("mtot", _d * 4), ("body", _i * 4)]
                + [(k, _d) for k in ("lever", "k_wave", "inv_u_hump", "tf_m", "tf_inv_b", "tf_vmin", "alpha_up",
                                     "alpha_dn", "loss_up", "loss_dn", "min_half", "max_half", "f_rest", "arm_w")]
                + [("wagner", _i), ("memory", _i), ("models", _fp), ("datas", _fp)]
                + [(k, _fp) for k in ("state", "sens", "energy", "p_last", "acc_sum", "cum", "xfrc", "wind", "ctrl",
                                      "steps", "z1", "z2", "w_prev", "t_prev", "t_cross", "f_tail", "f_wake", "eta",
                                      "armed", "has_ref", "flow")])


def open_library(path: Path) -> ctypes.CDLL:
    """ctypes handle on a built library, with the argument types declared and the struct
    layouts checked against the C compiler's."""
    lib = cbuild.open_library(path, "plant_abi", ABI, PlantBackendUnavailable)
    lib.plant_ctx_size.restype = ctypes.c_long
    lib.plant_flow_size.restype = ctypes.c_long
    if lib.plant_ctx_size() != ctypes.sizeof(_Ctx) or lib.plant_flow_size() != ctypes.sizeof(_Flow):
        raise PlantBackendUnavailable(f"{path}: struct layout differs from cstep.py's "
                                      f"({lib.plant_ctx_size()}/{ctypes.sizeof(_Ctx)}, "
                                      f"{lib.plant_flow_size()}/{ctypes.sizeof(_Flow)})")
    _check_constants(lib, path)
    lib.plant_step.argtypes = [_fp, ctypes.c_int, _fp, _fp, _fp]
    lib.plant_step.restype = ctypes.c_int
    lib.plant_pool_new.argtypes = [ctypes.c_int]
    lib.plant_pool_new.restype = _fp
    lib.plant_pool_free.argtypes = [_fp]
    lib.plant_pool_free.restype = None
    lib.plant_pool_threads.argtypes = [_fp]
    lib.plant_pool_threads.restype = ctypes.c_int
    lib.plant_step1.argtypes = [_fp, ctypes.c_int, ctypes.c_int64, _d, _d, _d]
    lib.plant_step1.restype = ctypes.c_int
    lib.plant_update_force.argtypes = [_fp, ctypes.c_int, _fp]
    lib.plant_update_force.restype = ctypes.c_int
    return lib


def _check_constants(lib: ctypes.CDLL, path: Path) -> None:
    """The constants plant_step.c keeps must equal their Python sources: a change made in one
    place only is an error here, not a silent difference between the engines."""
    from . import engine, flow, wake

    want = [*wake.JONES_A, *wake.JONES_B, math.pi, engine.H_FLOW, flow.JET_RAMP_FRACTION,
            *engine._ACC_X, engine._CUM[0], engine._CUM[1], engine._TE_VX,
            engine._TE_VY, *engine._VEL_X, *engine._VEL_Y]
    out = (ctypes.c_double * 64)()
    lib.plant_constants.argtypes = [_fp, ctypes.c_int]
    lib.plant_constants.restype = ctypes.c_int
    k = lib.plant_constants(out, 64)
    got = list(out[:k])
    if got != [float(x) for x in want]:
        raise RuntimeError(f"{path}: plant_step.c's constants {got} differ from the Python model's {want}; "
                           "change both (wake.py JONES_*, flow.py JET_RAMP_FRACTION, engine.py H_FLOW and "
                           "the sensor layout)")


def load() -> ctypes.CDLL:
    """The loaded library (built on first use). Raises PlantBackendUnavailable."""
    global _lib, _lib_path
    with _lock:
        if _lib is None:
            path = build()
            _lib, _lib_path = open_library(path), path
        return _lib


def library_path() -> Path | None:
    return _lib_path


def _ptr(a: np.ndarray) -> int:
    if not (a.flags.c_contiguous and a.dtype in (np.float64, np.int64)):
        raise TypeError("the C plant kernel needs C-contiguous float64 / int64 arrays")
    return a.ctypes.data


class CLink:
    """One engine's context for the C kernel. The engine's arrays must stay the same objects
    (they are only ever assigned into); `set_flow` after every change of the flow realisation."""

    def __init__(self, eng, nthread: int = 1, lib: ctypes.CDLL | None = None):
        self.lib = lib or load()
        self.eng = eng
        self.nthread = max(1, min(int(nthread), eng.n))  # no idle workers beyond one per fish
        pw, tf = eng.power, eng.tail
        c = _Ctx()
        c.n, c.nstate, c.nsens, c.nbody, c.K = eng.n, eng.nstate, eng.nsens, eng.nbody, eng.K
        c.still = int(eng._still)
        c.dt = eng.dt
        c.pw_c, c.pw_inv_c, c.pw_inv_eta_g = pw.c, pw.inv_c, pw.inv_eta_g
        c.pw_p_idle_servo, c.pw_k_friction, c.pw_inv_eta_bec = pw.p_idle_servo, pw.k_friction, pw.inv_eta_bec
        c.pw_p_idle, c.pw_p_max = pw.p_idle, float(pw.p_max) if math.isfinite(pw.p_max) else 1e308
        c.ma[:] = eng.ma_list
        c.mtot[:] = eng.mtot_list
        c.body[:] = eng.body_list
        c.lever, c.k_wave, c.inv_u_hump = eng.lever, eng.k_wave, eng.inv_u_hump
        c.tf_m, c.tf_inv_b, c.tf_vmin = tf.m, tf.inv_b, tf.v_min
        c.alpha_up, c.alpha_dn, c.loss_up, c.loss_dn = tf.alpha_up, tf.alpha_dn, tf.loss_up, tf.loss_dn
        c.min_half, c.max_half, c.f_rest, c.arm_w = tf.min_half, tf.max_half, tf.f_rest, tf.arm_w
        c.wagner, c.memory = int(tf.wagner), int(tf.memory)
        self._models = (ctypes.c_void_p * eng.n)(*[m._address for m in eng.models])
        self._datas = (ctypes.c_void_p * eng.n)(*[d._address for d in eng.datas])
        c.models = ctypes.addressof(self._models)
        c.datas = ctypes.addressof(self._datas)
        for k in ("state", "sens", "energy", "p_last", "acc_sum", "cum", "xfrc", "wind", "ctrl", "steps"):
            setattr(c, k, _ptr(getattr(eng, k)))
        for k in ("z1", "z2", "w_prev", "t_prev", "t_cross", "f_tail", "f_wake", "eta", "armed", "has_ref"):
            setattr(c, k, _ptr(getattr(tf, k)))
        self._flows = (_Flow * eng.n)()
        c.flow = ctypes.addressof(self._flows)
        self.ctx = c
        self._cp = ctypes.addressof(c)
        self._keep: list = []
        self._gust_fields: list = []  # [field, gust period, its fish as (engine index, local row), table pointed to]
        self._step1 = self.lib.plant_step1
        from .engine import H_FLOW  # engine imports this module

        self._h = H_FLOW
        # worker threads kept between calls (none for one thread); freed by close()
        self._pool = None
        self._pool_pid = None
        self._closed = False
        self._new_pool()

    def _new_pool(self) -> None:
        self._pool = self.lib.plant_pool_new(self.nthread) if self.nthread > 1 else None
        self._pool_pid = os.getpid()
        if self.nthread > 1 and not self._pool:
            raise MemoryError("the C plant kernel could not allocate its thread pool")

    @property
    def threads(self) -> int:
        """Threads a batch step runs on (fewer than asked if some could not be started)."""
        return self.lib.plant_pool_threads(self._pool)

    def close(self) -> None:
        """Stop the pool's threads (idempotent; also when the link is collected)."""
        pool, self._pool = getattr(self, "_pool", None), None
        self._closed = True
        if pool and self._pool_pid == os.getpid():  # a forked child's copy has no threads to stop
            self.lib.plant_pool_free(pool)

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    # ---- flows ---------------------------------------------------------------------------
    def set_flow(self) -> None:
        """Copy the engine's flow realisation (specs, wave-maker phases, gust tables, jets)."""
        eng = self.eng
        self.ctx.plume = int(bool(getattr(eng, "_plume", False)))
        flow = eng.flow
        if hasattr(flow, "fields"):  # FlowMix
            groups = [(f, [(int(i), int(flow.local[i])) for i in m]) for f, m in zip(flow.fields, flow.members)]
        else:
            groups = [(flow, [(i, i) for i in range(eng.n)])]
        self._keep = []
        self._gust_fields = []
        for field, fish in groups:
            s = field.spec
            jets = np.array([[j.t0, j.duration, j.speed, 0.0 if j.x0 is None else j.x0, j.width,
                              0.0 if j.x0 is None else 1.0] for j in s.jets], dtype=float).reshape(-1, 6)
            self._keep.append(jets)
            for i, loc in fish:
                f = self._flows[i]
                f.active = int(not (s.is_still and s.gust_frac is None))
                f.inflow = s.inflow
                f.has_lat = int(s.lateral_hz is not None)
                f.lat_hz = s.lateral_hz or 0.0
                f.lat_amp = s.lateral_amp
                f.lat_phase = float(field._lat_phase[loc])
                f.has_gust = int(s.gust_frac is not None)
                f.gust_frac = s.gust_frac or 0.0
                f.gust_period = s.gust_period
                f.plume = int(any(j.x0 is not None for j in s.jets))
                f.njet = len(s.jets)
                f.jets = jets.ctypes.data if len(s.jets) else None
            if s.gust_frac is not None:
                self._gust_fields.append([field, s.gust_period, fish, None])
        for g in self._gust_fields:
            self._point_gusts(g)

    def _point_gusts(self, g) -> None:
        field, _, fish, _ = g
        tab = field._gust
        g[3] = tab
        for i, loc in fish:
            self._flows[i].gust = tab.ctypes.data + loc * tab.strides[0]
            self._flows[i].ngust = tab.shape[1]

    def _ensure_gusts(self, t_max: float) -> None:
        """Gust values for every time the kernel may ask up to plant time t_max (FlowField
        draws value k as the k-th draw of the fish's stream, so drawing ahead changes nothing)."""
        for g in self._gust_fields:
            field, period = g[0], g[1]
            field._extend_gusts(int(math.floor(t_max / period)) + 3)
            if field._gust is not g[3]:
                self._point_gusts(g)

    def _t_max(self, steps_end: float) -> float:
        e = self.eng
        return steps_end * e.dt + 0.5 * e.K * e.dt + 2 * self._h  # the latest time the update asks

    # ---- stepping ------------------------------------------------------------------------
    def step(self, idx: np.ndarray, nsteps: np.ndarray) -> None:
        """Fish idx (int64) by nsteps (int64, same length) steps; ctrl rows already set."""
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        ns = np.ascontiguousarray(nsteps, dtype=np.int64)
        if self._gust_fields:
            self._ensure_gusts(self._t_max(float((self.eng.steps[idx] + ns).max())))
        if self._closed:
            raise RuntimeError("this plant was closed")
        if self._pool_pid != os.getpid():  # forked: the parent's workers are not in this process
            self._new_pool()
        self._check(self.lib.plant_step(self._cp, len(idx), idx.ctypes.data, ns.ctypes.data, self._pool))

    def step1(self, i: int, nsteps: int, s0: float, s1: float, s2: float) -> None:
        """One fish at setpoints (s0, s1, s2) (the FishPlant path: plain arguments, no arrays)."""
        if self._gust_fields:
            self._ensure_gusts(self._t_max(float(self.eng.steps[i] + nsteps)))
        rc = self._step1(self._cp, i, nsteps, s0, s1, s2)
        if rc:
            self._check(rc)

    def update_force(self, idx: np.ndarray) -> None:
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        if self._gust_fields:
            self._ensure_gusts(self._t_max(float(self.eng.steps[idx].max())))
        self._check(self.lib.plant_update_force(self._cp, len(idx), idx.ctypes.data))

    @staticmethod
    def _check(rc: int) -> None:
        if rc != 0:
            raise RuntimeError(f"the C plant kernel failed ({rc}): {ERRORS.get(rc, 'unknown error')}")
