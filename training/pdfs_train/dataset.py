"""Cycle-level transitions (s_t, a_t, s_t+1) from the reference plant.

Recording: fish start at rest at the origin; at each decision (trial start, then every lead
wrap: one cycle) an action from a randomised gait schedule is applied through the CPG, cycle-
locked (docs/contracts.md 4). The schedule is rich in frequency switches of both signs and all
sizes: each cycle keeps the frequency command with probability `p_hold_freq` (mode const),
makes a small switch (|delta a0| in (1.5 tol, 0.3], either sign) with `p_small_switch`, and
otherwise jumps to a uniform new frequency; amplitude and steering are redrawn with their own
probabilities (steering half the time near zero, the policy's common case). A fraction
`flow_fraction` of the episode groups runs under a flow perturbation (`flow_specs`).

State s at a decision (`STATE_FIELDS`, pdfs_core.spec.state, all from the plant's ground truth):
  u_mean, v_mean, r_mean   body-frame mean velocities over the cycle just ended (m/s, rad/s)
  p_mean                   mean electrical power over that cycle (W)
  t_cyc                    its duration (s)
  u_end, v_end, r_end      body velocities at the decision instant
All are 0 at trial start (at rest, no cycle yet). The surrogate predicts the increment
[s_t+1 - s_t, dx, dy, dyaw] (`OUTPUT_FIELDS`), dx, dy the displacement in the body frame of the
pose at decision t and dyaw the heading change (wrapped).

File (`.npz`, schema `pdfs-dataset-1`): `state` float32 (E, K+1, S), `action` float32 (E, K, 3)
(act_v1, applied at decisions 0..K-1), `pose` float64 (E, K+1, 3) world (x, y, yaw) at each
decision, `time` float64 (E, K+1) plant time at each decision, `energy` float64 (E, K) per
cycle (J), `flow` str (E,) the episode's FlowSpec ("" still water), `split` int8 (E,) 0 train /
1 val / 2 test (70/15/15 by episode), `state_fields`, `output_fields` str, and `meta` (a JSON
string: schema, seed, the full TrainConfig, plant parameters, counts, wall time).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pdfs_core.spec.state import OUTPUT_FIELDS, STATE_FIELDS
from pdfs_train.config import DatasetConfig, TrainConfig
from pdfs_train.seeding import derive_seed, np_rng
from pdfs_train.surrogate.modes import classify

SCHEMA = "pdfs-dataset-1"
SPLIT_NAMES = ("train", "val", "test")


class DatasetError(ValueError):
    pass


@dataclass
class Transitions:
    x: np.ndarray      # (M, S + 6) = [s_t, a_t-1, a_t]
    y: np.ndarray      # (M, S + 3)
    mode: np.ndarray   # (M,)
    episode: np.ndarray
    step: np.ndarray


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


class Dataset:
    def __init__(self, state, action, pose, time_, energy, flow, split, meta: dict):
        self.state = np.asarray(state, np.float32)
        self.action = np.asarray(action, np.float32)
        self.pose = np.asarray(pose, np.float64)
        self.time = np.asarray(time_, np.float64)
        self.energy = np.asarray(energy, np.float64)
        self.flow = np.asarray(flow).astype(str)
        self.split = np.asarray(split, np.int8)
        self.meta = meta
        self.state_fields = tuple(meta.get("state_fields", STATE_FIELDS))
        self.output_fields = tuple(meta.get("output_fields", OUTPUT_FIELDS))
        E, K1, S = self.state.shape
        if self.action.shape != (E, K1 - 1, 3) or self.pose.shape != (E, K1, 3) or len(self.split) != E:
            raise DatasetError(f"inconsistent dataset arrays: state {self.state.shape}, action {self.action.shape}, "
                               f"pose {self.pose.shape}, split {self.split.shape}")

    @property
    def n_state(self) -> int:
        return self.state.shape[2]

    @property
    def s0(self) -> np.ndarray:
        return self.state[:, 0].mean(0)

    def split_indices(self, name: str) -> np.ndarray:
        return np.nonzero(self.split == SPLIT_NAMES.index(name))[0]

    def dpose(self) -> np.ndarray:
        """(E, K, 3): displacement in the body frame at decision t, and dyaw."""
        p0, p1 = self.pose[:, :-1], self.pose[:, 1:]
        dx, dy = p1[..., 0] - p0[..., 0], p1[..., 1] - p0[..., 1]
        c, s = np.cos(p0[..., 2]), np.sin(p0[..., 2])
        return np.stack([c * dx + s * dy, -s * dx + c * dy, _wrap(p1[..., 2] - p0[..., 2])], -1)

    def transitions(self, split: str | None, mode_tol: float) -> Transitions:
        ep = np.arange(len(self.split)) if split is None else self.split_indices(split)
        S = self.state[ep]
        A = self.action[ep]
        E, K = A.shape[:2]
        A_prev = np.concatenate([np.zeros((E, 1, 3), np.float32), A[:, :-1]], 1)
        x = np.concatenate([S[:, :-1], A_prev, A], -1).reshape(E * K, -1)
        y = np.concatenate([S[:, 1:] - S[:, :-1], self.dpose()[ep].astype(np.float32)], -1).reshape(E * K, -1)
        mode = classify(A.reshape(-1, 3), A_prev.reshape(-1, 3), mode_tol)
        return Transitions(x.astype(np.float32), y.astype(np.float32), np.asarray(mode),
                           np.repeat(ep, K), np.tile(np.arange(K), E))

    def state_bounds(self, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        """Range of each state field over the training episodes, widened by margin x span."""
        s = self.state[self.split_indices("train")].reshape(-1, self.n_state)
        lo, hi = s.min(0), s.max(0)
        span = np.maximum(hi - lo, 1e-6)
        return (lo - margin * span).astype(np.float32), (hi + margin * span).astype(np.float32)

    def mode_counts(self, mode_tol: float) -> dict:
        tr = self.transitions(None, mode_tol)
        return {name: int((tr.mode == m).sum()) for m, name in enumerate(("const", "up", "down"))}

    # ---- file ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        path = Path(path)
        meta = dict(self.meta, schema=SCHEMA, state_fields=list(self.state_fields), output_fields=list(self.output_fields))
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, state=self.state, action=self.action, pose=self.pose, time=self.time,
                            energy=self.energy, flow=self.flow, split=self.split,
                            state_fields=np.array(self.state_fields), output_fields=np.array(self.output_fields),
                            meta=np.array(json.dumps(meta)))
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> "Dataset":
        path = Path(path)
        if not path.exists():
            raise DatasetError(f"dataset {path} does not exist (run `pdfs train dataset` first)")
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z:
                raise DatasetError(f"{path} is not a pdfs dataset (no meta)")
            meta = json.loads(str(z["meta"]))
            if meta.get("schema") != SCHEMA:
                raise DatasetError(f"{path}: schema {meta.get('schema')!r}, expected {SCHEMA!r}")
            return cls(z["state"], z["action"], z["pose"], z["time"], z["energy"], z["flow"], z["split"], meta)


# ---- schedules --------------------------------------------------------------------------

def gait_schedule(n: int, k: int, cfg: DatasetConfig, tol: float, rng: np.random.Generator) -> np.ndarray:
    """(n, k, 3) act_v1 actions for n episodes of k decisions."""
    a = np.zeros((n, k, 3))
    a0 = rng.uniform(-1, 1, n)
    a1 = rng.uniform(-1, 1, n)
    a2 = _steer(n, cfg, rng)
    for j in range(k):
        if j > 0:
            u = rng.uniform(0, 1, n)
            small = (u >= cfg.p_hold_freq) & (u < cfg.p_hold_freq + cfg.p_small_switch)
            jump = u >= cfg.p_hold_freq + cfg.p_small_switch
            step = rng.uniform(min(1.5 * tol, 0.3), 0.3, n) * rng.choice([-1.0, 1.0], n)
            cand = a0 + step
            step = np.where((cand > 1) | (cand < -1), -step, step)    # reflect at the range ends
            a0 = np.where(small, np.clip(a0 + step, -1, 1), a0)
            a0 = np.where(jump, rng.uniform(-1, 1, n), a0)
            ca = rng.uniform(0, 1, n) < cfg.p_amp_change
            a1 = np.where(ca, rng.uniform(-1, 1, n), a1)
            cs = rng.uniform(0, 1, n) < cfg.p_steer_change
            a2 = np.where(cs, _steer(n, cfg, rng), a2)
        a[:, j] = np.stack([a0, a1, a2], 1)
    return a.astype(np.float32)


def _steer(n, cfg: DatasetConfig, rng) -> np.ndarray:
    near = rng.uniform(0, 1, n) < 0.5
    return np.clip(np.where(near, rng.normal(0, 0.15, n), rng.uniform(-1, 1, n)) * cfg.steer_scale, -1, 1)


# ---- recording ----------------------------------------------------------------------------

def record_plan(cfg: TrainConfig):
    """What `record` draws from the dataset stream before any plant runs: the gait schedules
    (E, K, 3) and, per group of n_fish episodes, its episode indices and FlowSpec. The groups
    are then independent (each its own plant, seeded by its first episode) and may run on any
    worker; `split_episodes` draws from the same stream after them, as it always has."""
    ds = cfg.dataset
    rng = np_rng(cfg.seed, "dataset")
    E, K, n_fish = ds.n_episodes, ds.cycles_per_episode, ds.n_fish
    actions = gait_schedule(E, K, ds, cfg.surrogate.mode_tol, rng)
    groups = []
    for g0 in range(0, E, n_fish):
        flow = ""
        if ds.flow_fraction > 0 and rng.uniform() < ds.flow_fraction:
            flow = str(rng.choice(list(ds.flow_specs)))
        groups.append((g0, min(E, g0 + n_fish), flow))
    return actions, groups, rng


def record_group(seed: int, g0: int, actions: np.ndarray, flow: str, params=None) -> dict:
    """One group of episodes (actions (n, K, 3), the first episode's index g0) on its own plant
    (`params`: PlantParams of a fitted fish, None for the shipped plant): the same arrays
    whichever process runs it."""
    from pdfs_train.envs.plant_runner import CycleSim

    n, K = actions.shape[:2]
    S = len(STATE_FIELDS)
    state = np.zeros((n, K + 1, S), np.float32)
    pose = np.zeros((n, K + 1, 3))
    tm = np.zeros((n, K + 1))
    energy = np.zeros((n, K))
    sim = CycleSim(n, flow=flow, seed=derive_seed(seed, f"dataset-plant-{g0}"), params=params)
    sim.reset()
    pose[:, 0] = sim.pose()
    tm[:, 0] = sim.time()
    for k in range(K):
        st = sim.run_cycle(actions[:, k])
        state[:, k + 1] = st.state
        pose[:, k + 1] = st.end_pose
        tm[:, k + 1] = st.end_time
        energy[:, k] = st.energy_j
    return {"state": state, "pose": pose, "time": tm, "energy": energy}


def record(cfg: TrainConfig, log=print, pool=None) -> Dataset:
    """Runs the plant under the gait schedules of `cfg.dataset` (seeded by cfg.seed). `pool`
    (`pdfs_train.workers`) spreads the groups of episodes over its workers; each group's
    arrays are bitwise those of a run on one worker."""
    from pdfs_train.workers import SerialPool

    ds, t0 = cfg.dataset, time.perf_counter()
    pool = pool or SerialPool()
    E, K = ds.n_episodes, ds.cycles_per_episode
    S = len(STATE_FIELDS)
    state = np.zeros((E, K + 1, S), np.float32)
    pose = np.zeros((E, K + 1, 3))
    tm = np.zeros((E, K + 1))
    energy = np.zeros((E, K))
    flows = np.empty(E, dtype=object)
    actions, groups, rng = record_plan(cfg)
    params = cfg.task.plant_params()  # task.plant_file: a fitted fish, or None (the shipped plant)
    jobs = [(g0, (cfg.seed, g0, actions[g0:g1], flow, params)) for g0, g1, flow in groups]
    done = 0
    for g0, res in pool.imap_unordered(record_group, jobs):
        g1 = next(b for a, b, _ in groups if a == g0)
        state[g0:g1], pose[g0:g1], tm[g0:g1], energy[g0:g1] = res["state"], res["pose"], res["time"], res["energy"]
        flows[g0:g1] = next(f for a, _, f in groups if a == g0)
        done += g1 - g0
        log(f"dataset: episodes {done}/{E} ({done * K} cycles, {time.perf_counter() - t0:.0f} s)")
    split = split_episodes(E, ds.split, rng)
    meta = {"seed": cfg.seed, "config": cfg.to_dict(), "episodes": E, "cycles_per_episode": K,
            "transitions": E * K, "wall_s": round(time.perf_counter() - t0, 2),
            "state_fields": list(STATE_FIELDS), "output_fields": list(OUTPUT_FIELDS)}
    return Dataset(state, actions, pose, tm, energy, flows.astype(str), split, meta)


def split_episodes(E: int, fractions, rng: np.random.Generator) -> np.ndarray:
    """70/15/15 (by default) by episode: a seeded permutation; each part gets >= 1 episode."""
    n_val = max(1, int(round(fractions[1] * E)))
    n_test = max(1, int(round(fractions[2] * E)))
    n_train = E - n_val - n_test
    if n_train < 1:
        raise DatasetError(f"{E} episodes are too few to split {fractions}")
    perm = rng.permutation(E)
    split = np.zeros(E, np.int8)
    split[perm[n_train:n_train + n_val]] = 1
    split[perm[n_train + n_val:]] = 2
    return split
