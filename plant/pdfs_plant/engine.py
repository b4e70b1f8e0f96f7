"""The engine that steps n fish of the reference plant, in one of two backends (`BACKENDS`):
"c" (cstep.py, csrc/plant_step.c: the fast one, the default) and "python" (this module:
`mujoco.rollout` on a thread pool and numpy over the fish, one fish or a batch alike: the
oracle the C one is tested against, and the fallback without a compiler). `FishPlant` and
`PlantBatch` (model.py) are its public faces; the timing within a physics step is in model.py's
docstring.
"""

from __future__ import annotations

import copy
import logging
import math
import os
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from . import cstep
from .flow import FlowField, FlowMix, FlowSpec, per_fish_specs
from .mjcf import BODIES, SENSOR_LAYOUT, added_mass, load_model
from .params import PlantParams
from .power import PowerModel
from .wake import TailForce


_log = logging.getLogger(__name__)

#: the engines that step the plant: "c" (csrc/plant_step.c: the stepping loop and the explicit
#: force, power and flow model in C, every fish's steps in one call, threads for a batch) and
#: "python" (this module: the oracle the C engine is tested against)
BACKENDS = ("c", "python")
_fallback_logged = False


def resolve_backend(backend: str | None) -> str:
    """The engine to use: `backend` if given; else $PDFS_PLANT_BACKEND if set; else "c" when
    its kernel builds here, "python" (with one logged warning) when it does not."""
    global _fallback_logged
    explicit = backend is not None or bool(os.environ.get("PDFS_PLANT_BACKEND"))
    name = backend if backend is not None else (os.environ.get("PDFS_PLANT_BACKEND") or "c")
    if name not in BACKENDS:
        raise ValueError(f"plant backend must be one of {', '.join(BACKENDS)}, got {name!r}")
    if name == "c":
        try:
            cstep.load()
        except cstep.PlantBackendUnavailable as e:
            if explicit:
                raise
            if not _fallback_logged:
                _log.warning("C plant kernel unavailable, using the Python engine: %s", e)
                _fallback_logged = True
            return "python"
    return name

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
_L = SENSOR_LAYOUT
_ACC_X = [_L["acc"], _L["acc1"], _L["acc2"], _L["acc3"]]  # sensordata: axial (x) acceleration of head, link1..3 COM
_VEL_X = [_L["head_vel"], _L["vel1"], _L["vel2"], _L["vel3"]]  # sensordata: x velocity of head, link1..3 COM
_VEL_Y = [i + 1 for i in _VEL_X]  # (y follows x)
_CUM = [_L["gyro"] + 2, _L["head_vel"], _L["head_vel"] + 1]  # gyro z, head u, head v: integrated for the cycle statistics
_TE_VX = _L["te_vel"]  # the fin's trailing edge, velocity in the fin frame (x, y)
_TE_VY = _TE_VX + 1
H_FLOW = 1e-3  # s: the central difference of the medium's velocity in the force update
_G = 9.80665  # standard gravity for the IMU's specific force (the sensor sees true g)


def _as_rows(x, n: int, width: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape == (width,):
        a = np.broadcast_to(a, (n, width))
    if a.shape != (n, width):
        raise ValueError(f"{what} must have shape ({n}, {width}) or ({width},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {a}")
    return a


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


class _Engine:
    """n fish. `inline` steps one MjData per fish in this thread; otherwise mujoco.rollout."""

    def __init__(self, n: int, params: PlantParams, flow: FlowSpec | str | None | Sequence, seed, inline: bool,
                 nthread: int | None = None, backend: str | None = None):
        if n < 1:
            raise ValueError(f"need at least one fish, got n={n}")
        if params.force_update_steps < 1:
            raise ValueError("force_update_steps must be >= 1")
        self.p = params
        self.n = n
        spec = per_fish_specs(flow, n)
        # one spec for every fish (flow_spec), or one per fish (flow_specs; flow_spec None)
        self.flow_spec = spec if isinstance(spec, FlowSpec) else None
        self.flow_specs = [spec] * n if isinstance(spec, FlowSpec) else spec
        self._still = all(s.is_still and s.gust_frac is None for s in self.flow_specs)
        base = load_model(params)
        # in still water all fish share one MjModel (cache-friendly); with a flow each fish
        # needs its own copy for its own opt.wind
        self.models = [base] * n if self._still else [base] + [copy.copy(base) for _ in range(n - 1)]
        self.nstate = mujoco.mj_stateSize(base, _STATE)
        self.nsens = base.nsensordata
        self.nbody = base.nbody
        self.link3 = base.body("link3").id
        self.body_ids = np.array([base.body(b).id for b in BODIES])
        am = added_mass(mujoco.MjSpec.from_file(params.mjcf), params) if params.added_mass_factor > 0 else {}
        self.ma = np.array([am.get(b, (0.0, 0.0))[0] for b in BODIES])  # lateral added mass, kg
        self.m_phys = base.body_mass[self.body_ids] - self.ma  # the bodies' own (displaced) mass
        self.ma_list = [float(x) for x in self.ma]
        self.mtot_list = [float(x) for x in self.m_phys + self.ma]
        self.body_list = [int(b) for b in self.body_ids]
        self._ix0 = np.zeros(1, dtype=np.int64)
        self._chain = np.array([base.body("link1").pos[0], base.body("link2").pos[0],
                                base.body("link3").pos[0], base.site("te").pos[0]])
        self.lever = float(base.site("te").pos[0] - base.body_ipos[self.link3][0])  # COM -> edge
        hg = base.geom("head").size  # surface wave drag at the head (params.py, docs/plant.md)
        frontal = math.pi * float(hg[1]) * float(hg[2])
        self.k_wave = (0.5 * params.water_density * frontal * params.wave_drag_cd_max) if params.wave_drag else 0.0
        self.inv_u_hump = 1.0 / (params.wave_drag_fr_hump * math.sqrt(params.g * params.body_length_m))
        self.dt = params.dt
        self.K = params.force_update_steps
        self.power = PowerModel(params)
        self.tail = TailForce(n, params)
        self.inline = inline
        self.backend = resolve_backend(backend)
        self._c = None  # the C engine's link (cstep.CLink) when backend == "c"
        self._scratch = mujoco.MjData(base)
        if self.backend == "c":  # one MjData per fish, stepped in C
            self.datas = [mujoco.MjData(mm) for mm in self.models]
        else:
            nt = 1 if inline else (min(os.cpu_count() or 1, n) if nthread is None else nthread)
            self._roll = mj_rollout.Rollout(nthread=nt)
            self.datas = [mujoco.MjData(base) for _ in range(max(nt, 1))]
        self.state = np.zeros((n, self.nstate))
        self.sens = np.zeros((n, self.nsens))
        self.steps = np.zeros(n, dtype=np.int64)
        self.energy = np.zeros(n)
        self.p_last = np.zeros(n)
        self.acc_sum = np.zeros((n, 4))  # axial accelerations summed since the last force update
        self.cum = np.zeros((n, 3))  # integrals of gyro z (rad), head u, v (m)
        self.xfrc = np.zeros((n, self.nbody, 6))  # applied forces (MuJoCo's xfrc_applied layout)
        self.wind = np.zeros((n, 2))
        self.ctrl = np.zeros((n, 3))
        self._rngs = self._spawn(seed)
        if self.backend == "c":
            nt = 1 if inline else (min(os.cpu_count() or 1, n) if nthread is None else nthread)
            self._c = cstep.CLink(self, nthread=nt)
        self.reset(None, None)

    def close(self) -> None:
        roll = getattr(self, "_roll", None)
        if roll is not None:
            self._roll = None
            roll.close()
        link = getattr(self, "_c", None)
        if link is not None:
            link.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    # ---- seeding -----------------------------------------------------------------------
    def _spawn(self, seed):
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        return [np.random.default_rng(c) for c in ss.spawn(self.n)]

    def _episode_rngs(self):
        return [np.random.default_rng(r.integers(0, 2**63)) for r in self._rngs]

    # ---- reset -------------------------------------------------------------------------
    def reset(self, seed, pose, velocity=None, idx=None) -> None:
        """Fish idx (default all) back to rest at pose / with velocity, each with its next flow
        realisation (or, for all fish, re-seeded when seed is given)."""
        if idx is None:
            if seed is not None:
                self._rngs = self._spawn(seed)
            rngs = self._episode_rngs()
            self.flow = FlowField(self.flow_spec, rngs) if self.flow_spec is not None else FlowMix(self.flow_specs, rngs)
            self._plume = self.flow.needs_position
            ix = np.arange(self.n)
        else:
            if seed is not None:
                raise ValueError("seed re-seeds every fish: call reset(seed=...) without idx, or "
                                 "reset(idx=...) without seed for the fish's next episode")
            ix = np.unique(np.asarray(idx, dtype=np.int64).reshape(-1))
            if len(ix) == 0:
                return
            if ix[0] < 0 or ix[-1] >= self.n:
                raise ValueError(f"idx must be fish numbers in [0, {self.n}), got {idx!r}")
            self.flow.redraw(ix, [np.random.default_rng(self._rngs[i].integers(0, 2**63)) for i in ix.tolist()])
        if self._c is not None:
            self._c.set_flow()
        m = len(ix)
        poses = np.zeros((m, 3)) if pose is None else _as_rows(pose, m, 3, "pose")
        vels = np.zeros((m, 3)) if velocity is None else _as_rows(velocity, m, 3, "velocity")
        d = self._scratch
        for row, i in enumerate(ix.tolist()):
            for dd in (d, self.datas[i]) if self.inline or self._c is not None else (d,):
                mujoco.mj_resetData(self.models[i], dd)
                dd.qpos[:3] = poses[row]
                cy, sy = math.cos(poses[row, 2]), math.sin(poses[row, 2])
                u, v, r = vels[row]
                dd.qvel[:3] = (cy * u - sy * v, sy * u + cy * v, r)
                mujoco.mj_forward(self.models[i], dd)
            mujoco.mj_getState(self.models[i], d, self.state[i], _STATE)
            self.sens[i] = d.sensordata
            self.models[i].opt.wind[:] = 0.0
        self.steps[ix] = 0
        self.wind[ix] = 0.0
        self.energy[ix] = 0.0
        self.cum[ix] = 0.0
        self.acc_sum[ix] = 0.0
        self.ctrl[ix] = 0.0
        self.xfrc[ix] = 0.0
        self.tail.reset(ix)
        self.p_last[ix] = self.power.total_power(self.sens[ix, 0:3], self.sens[ix, 3:6])
        if self._c is not None:
            self._c.update_force(ix)
        else:
            self._update_force(ix)

    # ---- stepping ----------------------------------------------------------------------
    def step_one(self, sp, nsteps: int) -> None:
        """One fish's `step` (FishPlant, CycleRunner's fleet): the C engine's inline call with
        Python floats, or the numpy path for one fish."""
        if self._c is None:
            self.step(self._ix0, np.asarray(sp, dtype=float).reshape(1, 3), nsteps)
            return
        p = self.p
        lim = p.joint_limit_rad
        s0, s1, s2 = (min(max(float(v), -lim), lim) for v in sp)
        if p.servo_slew_rad_s is not None:
            dq = p.servo_slew_rad_s * self.dt * nsteps
            c0, c1, c2 = self.ctrl[0]
            s0 = c0 + min(max(s0 - c0, -dq), dq)
            s1 = c1 + min(max(s1 - c1, -dq), dq)
            s2 = c2 + min(max(s2 - c2, -dq), dq)
        self._c.step1(0, nsteps, s0, s1, s2)

    def step(self, idx: np.ndarray, setpoints: np.ndarray, nsteps) -> None:
        """Advance fish idx by nsteps (int or per-fish array) with setpoints held."""
        if self.inline and self._c is not None:
            ns = np.broadcast_to(np.asarray(nsteps, dtype=np.int64), idx.shape)
            for row in range(len(idx)):
                self.step_one(setpoints[row], int(ns[row]))
            return
        p = self.p
        sp = np.clip(setpoints, -p.joint_limit_rad, p.joint_limit_rad)
        if p.servo_slew_rad_s is not None:
            lim = p.servo_slew_rad_s * self.dt * np.asarray(nsteps, dtype=float).reshape(-1, 1)
            prev = self.ctrl[idx]
            sp = prev + np.clip(sp - prev, -lim, lim)
        self.ctrl[idx] = sp
        remaining = np.broadcast_to(np.asarray(nsteps, dtype=np.int64), idx.shape).copy()
        if np.any(remaining < 0):
            raise ValueError("nsteps must be >= 0")
        if self._c is not None:  # a fish with 0 steps only takes its setpoints
            self._c.step(idx, remaining)
            return
        while True:
            live = remaining > 0
            if not live.any():
                return
            ix = idx[live]
            k = np.minimum(remaining[live], self.K - self.steps[ix] % self.K)
            for kk in np.unique(k):
                self._advance(ix[k == kk], int(kk))
            remaining[live] -= k

    def _advance(self, ix: np.ndarray, k: int) -> None:
        """k steps of fish ix through mujoco.rollout (the batch path)."""
        nb = len(ix)
        ctrl = np.zeros((nb, 1, 3 + 6 * self.nbody))
        ctrl[:, 0, 0:3] = self.ctrl[ix]
        ctrl[:, 0, 3:] = self.xfrc[ix].reshape(nb, -1)
        state = np.empty((nb, k, self.nstate))
        sb = np.empty((nb, k, self.nsens))
        self._roll.rollout(
            [self.models[i] for i in ix], self.datas, self.state[ix], ctrl,
            control_spec=_CONTROL, nstep=k, state=state, sensordata=sb,
        )
        self.state[ix] = state[:, -1]
        self.sens[ix] = sb[:, -1]
        pw = self.power.total_power(sb[:, :, 0:3], sb[:, :, 3:6])
        dt = self.dt
        e = self.energy[ix]
        acc = self.acc_sum[ix]
        cum = self.cum[ix]
        for j in range(k):  # one step at a time: the same sums however the steps are chunked
            e += pw[:, j] * dt
            acc += sb[:, j, _ACC_X]
            cum += sb[:, j, _CUM] * dt
        self.energy[ix] = e
        self.p_last[ix] = pw[:, -1]
        self.acc_sum[ix] = acc
        self.cum[ix] = cum
        self.steps[ix] += k
        due = self.steps[ix] % self.K == 0
        if due.all():
            self._update_force(ix)
        elif due.any():
            self._update_force(ix[due])

    def _update_force(self, ix: np.ndarray) -> None:
        """Recompute the explicit forces of fish ix from their latest state and sensors."""
        st = self.state[ix]
        sens = self.sens[ix]
        th = np.cumsum(st[:, 3:7], axis=1)  # headings of head, link1, link2, link3
        c = np.cos(th)
        s = np.sin(th)
        c3, s3 = c[:, 3], s[:, 3]
        t = self.steps[ix] * self.dt
        still = self._still
        # 1) added mass. The lateral added mass ma rides in the body mass (MuJoCo integrates it
        #    implicitly); for a body with added mass (0, ma) along its (x, y) axes, Kirchhoff's
        #    equations differ from the isotropic ma by F = (ma du/dt, ma r u) and the Munk moment
        #    N = -ma u v (body frame, (u, v) the COM velocity relative to the water, r the yaw
        #    rate, du/dt = a_x + r v). a_x is the accelerometer's mean over the last update
        #    interval, one update late: (m + ma) a_k = F + ma a_(k-1) contracts to m a = F
        #    (factor ma/(m+ma) < 1).
        wind = self.wind[ix]
        wx = wind[:, :1]
        wy = wind[:, 1:]
        u = sens[:, _VEL_X] - (c * wx + s * wy)
        v = sens[:, _VEL_Y] - (-s * wx + c * wy)
        r = np.cumsum(st[:, 9:13], axis=1)
        ma = self.ma
        acc = self.acc_sum[ix] * (1.0 / self.K)  # mean over the update interval: unbiased by
        self.acc_sum[ix] = 0.0  #                   the ripple the held forces leave inside it
        fbx = ma * (acc + r * v)
        fby = ma * (r * u)
        fx = c * fbx - s * fby
        fy = s * fbx + c * fby
        tz = -ma * u * v
        if not still:
            # 2) an accelerating medium pushes the fish (Froude-Krylov + lateral added mass)
            h = H_FLOW
            tm = t + 0.5 * self.K * self.dt
            if self._plume:  # the water's velocity along the head's path (material derivative)
                xd = st[:, 7]
                xm = st[:, 1] + xd * 0.5 * self.K * self.dt
                xa, xb = xm + xd * h, xm - xd * h
            else:
                xa = xb = None
            du = (self.flow.velocity(tm + h, ix, xa) - self.flow.velocity(tm - h, ix, xb)) / (2 * h)
            along = du[:, :1] * c + du[:, 1:2] * s
            fx += (self.m_phys + self.ma) * du[:, :1] - self.ma * along * c
            fy += (self.m_phys + self.ma) * du[:, 1:2] - self.ma * along * s
        # 3) surface wave drag on the head (the bow wave; params.py, docs/plant.md)
        if self.k_wave > 0.0:
            u0 = u[:, 0]
            r4 = (u0 * self.inv_u_hump) ** 4
            fw = -self.k_wave * r4 / (1.0 + r4) * np.abs(u0) * u0
            fx[:, 0] += c[:, 0] * fw
            fy[:, 0] += s[:, 0] * fw
        # 4) Lighthill's tail force at the trailing edge, with the Wagner lag and wake memory
        vx = sens[:, _TE_VX] - (c3 * wind[:, 0] + s3 * wind[:, 1])  # edge velocity rel. water, fin frame
        vy = sens[:, _TE_VY] - (-s3 * wind[:, 0] + c3 * wind[:, 1])
        fxl, fyl = self.tail.update(ix, t, vx, vy)
        tfx = c3 * fxl - s3 * fyl
        tfy = s3 * fxl + c3 * fyl
        fx[:, 3] += tfx
        fy[:, 3] += tfy
        xf = self.xfrc
        b = self.body_ids
        tz[:, 3] += self.lever * (c3 * tfy - s3 * tfx)  # r x F, r = lever (c3, s3)
        for j in range(4):
            xf[ix, b[j], 0] = fx[:, j]
            xf[ix, b[j], 1] = fy[:, j]
            xf[ix, b[j], 5] = tz[:, j]
        if not still:
            xm = st[:, 1] + st[:, 7] * 0.5 * self.K * self.dt if self._plume else None
            w = self.flow.velocity(t + 0.5 * self.K * self.dt, ix, xm)
            self.wind[ix] = w
            for row, i in enumerate(ix):
                self.models[i].opt.wind[0] = w[row, 0]
                self.models[i].opt.wind[1] = w[row, 1]

    # ---- read-outs (arrays over all fish) ----------------------------------------------
    def t(self) -> np.ndarray:
        return self.steps * self.dt

    def pose(self) -> np.ndarray:
        q = self.state[:, 1:4].copy()
        q[:, 2] = _wrap(q[:, 2])
        return q

    def velocity_body(self) -> np.ndarray:
        yaw = self.state[:, 3]
        c, s = np.cos(yaw), np.sin(yaw)
        xd, yd, r = self.state[:, 7], self.state[:, 8], self.state[:, 9]
        return np.stack([c * xd + s * yd, -s * xd + c * yd, r], axis=1)

    def joint_angles(self) -> np.ndarray:
        return self.state[:, 4:7].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.state[:, 10:13].copy()

    def trailing_edge(self) -> np.ndarray:
        """World (x, y) of the caudal fin's trailing edge (n, 2), from the planar chain."""
        st = self.state
        th = np.cumsum(st[:, 3:7], axis=1)
        off = self._chain  # x offsets: head->j1, j1->j2, j2->j3, j3->edge (all < 0)
        x = st[:, 1] + (np.cos(th) * off).sum(axis=1)
        y = st[:, 2] + (np.sin(th) * off).sum(axis=1)
        return np.stack([x, y], axis=1)

    def imu_truth(self) -> tuple[np.ndarray, np.ndarray]:
        sf = self.sens[:, 6:9].copy()
        sf[:, 2] += _G  # the model runs without gravity (neutral buoyancy); the IMU feels g
        return sf, self.sens[:, 9:12].copy()
