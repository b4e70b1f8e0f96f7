"""The lockstep chunk's coupling in C (csrc/emu_chunk.c), the emulator's default path.

`FastChunk(fw, coupling)` binds one board (a loaded `FirmwareLib`) and one plant
(`PlantCoupling`, C plant backend) to the coupling unit: one ctypes call per chunk runs the
servos, the plant's steps, the IMU and power sensor models, the host's bytes into the RX line,
the firmware's advance and the board's TX bytes (lockstep.py, steps 2-5). The timed faults,
the link faults, the link monitor and the tracker stay in Python around that call (they run
at most once per chunk and own the emulator's text and counts).

The unit calls the plant's `plant_step1` and the firmware's `pdfs_sim_*` through function
pointers taken from the two loaded libraries, so it links against neither: the firmware
library stays a pure build of the firmware with its sim HAL (a private copy per board works
as before), and the plant library stays the plant's.

The Python coupling (plant_coupling.py + lockstep.py) is the oracle, selected by
`EmulatorOptions.coupling = "python"` or `PDFS_EMU_COUPLING=python`; tests/emulator/
test_fast_chunk.py holds the two to the same board bytes, logs and plant truth, bitwise.

Build: on first use with the system C compiler, `-O2 -fno-fast-math -ffp-contract=off
-fno-math-errno -fPIC -shared` (the plant kernel's flags), into the cache of
pdfs_core.cbuild (`$PDFS_CACHE_DIR`, else `$XDG_CACHE_HOME/pdfs`, else `~/.cache/pdfs`),
`emu_chunk/<key>/emu_chunk.so`, the key a hash of the source, the flags and the compiler.
`FastChunkUnavailable` says why the fast path cannot run (no compiler, the Python plant
backend, a rotated IMU mount); the lockstep then runs the Python coupling and says so once.
"""

from __future__ import annotations

import ctypes
import platform
import threading
from pathlib import Path

import numpy as np

from pdfs_core import cbuild

SOURCE = Path(__file__).resolve().parent / "csrc" / "emu_chunk.c"
ABI = 2
FLAGS = ["-O2", "-fno-fast-math", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared"]
ENEED_Z = -1000            # EMU_ENEED_Z
Z_BLOCK = 1024             # IMU samples' worth of normals drawn at a time (10 s at 100 Hz)
TX_CAP = 1 << 16
BURST_MAX = 16             # chunks one emu_chunks call may run (the record's rows)
REC_TX_END, REC_RX_TAKEN, REC_STEPS, REC_X, REC_Y, REC_YAW, REC_Q1, REC_Q2, REC_Q3, REC_ENERGY, REC_N = range(11)

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None


class FastChunkUnavailable(RuntimeError):
    """The C coupling cannot run for this emulator (the message says why)."""


_fp = ctypes.c_void_p
_d = ctypes.c_double
_i64 = ctypes.c_int64
_f = ctypes.c_float


class _Ctx(ctypes.Structure):
    """emu_ctx (emu_chunk.c)."""
    _fields_ = ([(k, _fp) for k in ("plant_ctx", "plant_step1", "servo_us", "set_imu", "set_power", "uart_rx",
                                    "advance", "uart_tx", "sens", "energy", "ctrl", "state", "steps")]
                + [("nsteps", _i64), ("chunk_us", _i64)]
                + [(k, _d) for k in ("dt", "joint_limit", "slew_dt")] + [("has_slew", _i64)]
                + [(k, _d * 3) for k in ("center_us", "us_per_deg", "accept_min_us", "accept_max_us", "angle_rad",
                                         "accel_bias", "gyro_bias", "err_sf", "err_w")]
                + [(k, _d) for k in ("accel_walk", "gyro_walk", "accel_sigma", "gyro_sigma", "accel_range",
                                     "gyro_range", "temp_c", "g")]
                + [(k, _i64) for k in ("imu_every", "imu_calls")]
                + [("z", _fp), ("z_len", _i64), ("z_pos", _i64)]
                + [(k, _d) for k in ("energy_prev", "mean_power", "v_oc", "r_bat")]
                + [("tx_buf", _fp), ("tx_cap", _i64), ("tx_len", _i64)]
                + [("setpoints", _d * 3), ("imu_sf", _f * 3), ("imu_w", _f * 3), ("bus_v", _f), ("current_a", _f)]
                + [("status", _i64)])


def build(root: Path | None = None) -> Path:
    cc = cbuild.compiler(FastChunkUnavailable)
    return cbuild.build_cached("emu_chunk", SOURCE, cc, FLAGS, [platform.machine().encode()], ["-lm"],
                               FastChunkUnavailable, root)


def load() -> ctypes.CDLL:
    """The loaded coupling library (built on first use). Raises FastChunkUnavailable."""
    global _lib
    with _lock:
        if _lib is None:
            path = build()
            lib = cbuild.open_library(path, "emu_chunk_abi", ABI, FastChunkUnavailable)
            lib.emu_ctx_size.restype = ctypes.c_long
            if lib.emu_ctx_size() != ctypes.sizeof(_Ctx):
                raise FastChunkUnavailable(f"{path}: emu_ctx is {lib.emu_ctx_size()} bytes, fast_chunk.py's "
                                           f"{ctypes.sizeof(_Ctx)}")
            lib.emu_rec_len.restype = ctypes.c_long
            if lib.emu_rec_len() != REC_N:
                raise FastChunkUnavailable(f"{path}: a chunk record has {lib.emu_rec_len()} values, fast_chunk.py's {REC_N}")
            lib.emu_chunk.argtypes = [_fp, ctypes.c_char_p, _i64]
            lib.emu_chunk.restype = _i64
            lib.emu_chunks.argtypes = [_fp, ctypes.c_char_p, _i64, _i64, _fp]
            lib.emu_chunks.restype = _i64
            _lib = lib
        return _lib


def _addr(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


class FastChunk:
    """One board and one plant coupled in C. `chunk(rx)` runs one chunk and returns (RX bytes
    the line took, the board's TX bytes)."""

    def __init__(self, fw, coupling, chunk_us: int, nsteps: int) -> None:
        from pdfs_plant.sensors import G

        eng = coupling.plant._e
        clink = eng._c
        if clink is None:
            raise FastChunkUnavailable("the plant runs its Python backend (PDFS_PLANT_BACKEND=python or no C plant)")
        if not coupling.mount._identity:
            raise FastChunkUnavailable("the IMU mount is rotated (the C coupling has the contract's identity mount)")
        self.lib = load()
        self.fw, self.coupling, self.eng, self.clink = fw, coupling, eng, clink
        flib = fw._lib
        c = _Ctx()
        c.plant_ctx = clink._cp
        c.plant_step1 = _addr(clink.lib.plant_step1)
        for field, name in (("servo_us", "pdfs_sim_servo_us"), ("set_imu", "pdfs_sim_set_imu"),
                            ("set_power", "pdfs_sim_set_power"), ("uart_rx", "pdfs_sim_uart_rx"),
                            ("advance", "pdfs_sim_advance_us"), ("uart_tx", "pdfs_sim_uart_tx")):
            setattr(c, field, _addr(getattr(flib, name)))
        for k, dtype in (("sens", np.float64), ("energy", np.float64), ("ctrl", np.float64),
                         ("state", np.float64), ("steps", np.int64)):
            a = getattr(eng, k)
            if not (a.flags.c_contiguous and a.dtype == dtype):
                raise FastChunkUnavailable(f"the plant's {k} array is not C-contiguous {np.dtype(dtype).name}")
            setattr(c, k, a.ctypes.data)
        c.nsteps, c.chunk_us = int(nsteps), int(chunk_us)
        p = eng.p
        c.dt, c.joint_limit = eng.dt, p.joint_limit_rad
        c.has_slew = int(p.servo_slew_rad_s is not None)
        c.slew_dt = p.servo_slew_rad_s * eng.dt if p.servo_slew_rad_s is not None else 0.0
        servos = coupling.servos.servos
        if len(servos) != 3:
            raise FastChunkUnavailable(f"the servo bank has {len(servos)} servos, the C coupling 3")
        for j, s in enumerate(servos):
            c.center_us[j], c.us_per_deg[j] = float(s.center_us), float(s.us_per_deg)
            c.accept_min_us[j], c.accept_max_us[j] = float(s.accept_min_us), float(s.accept_max_us)
            c.angle_rad[j] = float(s.angle_rad)
        m = coupling.imu_model
        if np.shape(m.accel_bias) != (3,) or np.shape(m.gyro_bias) != (3,):
            raise FastChunkUnavailable("the IMU model is batched (one fish here)")
        c.accel_bias[:] = [float(v) for v in m.accel_bias]
        c.gyro_bias[:] = [float(v) for v in m.gyro_bias]
        c.err_sf[:] = [float(v) for v in coupling._imu_err[0]]
        c.err_w[:] = [float(v) for v in coupling._imu_err[1]]
        c.accel_walk, c.gyro_walk = m.accel_walk, m.gyro_walk
        c.accel_sigma, c.gyro_sigma = m.accel_sigma, m.gyro_sigma
        c.accel_range, c.gyro_range = m.accel_range, m.gyro_range
        c.temp_c, c.g = float(coupling.mount.temperature_c), G
        c.imu_every, c.imu_calls = coupling._imu_every, coupling._imu_calls
        self._per_sample = 6 + (3 if m.accel_walk else 0) + (3 if m.gyro_walk else 0)
        self._z = np.zeros(0)
        c.z, c.z_len, c.z_pos = None, 0, 0
        pw = coupling._power_model
        c.energy_prev, c.mean_power = coupling._energy_prev, coupling._mean_power
        c.v_oc, c.r_bat = pw.v_oc, pw.r_bat
        self._tx = ctypes.create_string_buffer(TX_CAP)
        self._txp = ctypes.addressof(self._tx)
        c.tx_buf, c.tx_cap, c.tx_len = self._txp, TX_CAP, 0
        self.ctx = c
        self._cp = ctypes.addressof(c)
        self._run = self.lib.emu_chunk
        self._runs = self.lib.emu_chunks
        self.rec = np.zeros((BURST_MAX, REC_N))
        self._recp = self.rec.ctypes.data
        self._gusts = bool(clink._gust_fields)
        self._nsteps = int(nsteps)

    def _refill(self) -> None:
        """The next block of the IMU model's standard normals (its generator, in order: the
        values NumPy's normal() would scale, draw for draw)."""
        c = self.ctx
        left = self._z[c.z_pos:c.z_len]
        self._z = np.ascontiguousarray(np.concatenate(
            [left, self.coupling.imu_model.rng.standard_normal(Z_BLOCK * self._per_sample)]))
        c.z, c.z_len, c.z_pos = self._z.ctypes.data, len(self._z), 0

    def chunk(self, rx: bytes | None) -> tuple[int, bytes]:
        if self._gusts:
            cl = self.clink
            cl._ensure_gusts(cl._t_max(float(self.eng.steps[0] + self._nsteps)))
        n = self._run(self._cp, rx, len(rx) if rx else 0)
        if n < 0:
            if n != ENEED_Z:
                raise RuntimeError(f"the C plant kernel failed ({n}) inside the emulator's chunk")
            self._refill()
            n = self._run(self._cp, rx, len(rx) if rx else 0)
            if n < 0:
                raise RuntimeError(f"the emulator's C chunk failed ({n})")
        k = self.ctx.tx_len
        if not k:
            return n, b""
        tx = ctypes.string_at(self._txp, k)
        if k == TX_CAP:
            tx += self.fw.uart_tx()
        return n, tx

    def chunks(self, rx: bytes | None, n: int) -> tuple[int, bytes]:
        """Up to n (<= BURST_MAX) chunks in a row; returns (chunks run, their TX bytes), each
        chunk's row in `self.rec` (REC_*: where its TX bytes end, the RX bytes taken so far,
        the plant's truth at its end). Runs fewer only where the TX buffer nears its end."""
        if not 1 <= n <= BURST_MAX:
            raise ValueError(f"a burst of {n} chunks: 1..{BURST_MAX}")
        if self._gusts:
            cl = self.clink
            cl._ensure_gusts(cl._t_max(float(self.eng.steps[0] + n * self._nsteps)))
        rx_len = len(rx) if rx else 0
        k = self._runs(self._cp, rx, rx_len, n, self._recp)
        status = self.ctx.status
        if status == ENEED_Z:
            self._refill()
        elif status:
            raise RuntimeError(f"the C plant kernel failed ({status}) inside the emulator's chunk")
        tx = ctypes.string_at(self._txp, self.ctx.tx_len) if self.ctx.tx_len else b""
        if k == 0 and status == ENEED_Z:
            return self.chunks(rx, n)
        return k, tx

    # -- what the chunk gave the firmware (tests, inspection) ------------------------------
    @property
    def imu_calls(self) -> int:
        return self.ctx.imu_calls

    def setpoints(self) -> np.ndarray:
        return np.array(self.ctx.setpoints[:])

    def last_imu(self) -> tuple[list[float], list[float]]:
        return list(self.ctx.imu_sf), list(self.ctx.imu_w)

    def last_power(self) -> tuple[float, float]:
        return self.ctx.bus_v, self.ctx.current_a

    def biases(self) -> tuple[list[float], list[float]]:
        return list(self.ctx.accel_bias), list(self.ctx.gyro_bias)


__all__ = ["FastChunk", "FastChunkUnavailable", "load", "build"]
