"""PlantVecEnv: the reference plant (MuJoCo) behind the same interface as SurrogateVecEnv.

Each step runs one CPG cycle per fish (until its own lead wrap, `CycleSim.run_cycle`), with the
firmware's observation bookkeeping (`ObsV1Board`): tracker fixes (noise, latency, dropouts) as
they are received, 100 Hz gyro z (IMU model) and power samples, the previous action. The task
and reward are `pdfs_train.envs.task`, computed from the plant's ground truth; e_pos at the
horizon uses the pose interpolated at exactly T inside the last cycle.

Whole-tank tasks (`task.distribution = "tank"`, envs/tank_tasks.py): the task's tank-frame
start pose places the walls around the fish; a fish whose position crosses one ends its
episode there (terminated, `left_tank` in its record). `queue_tasks` makes the next trials take
given tasks in order (an evaluation's stratified draw) instead of drawing them. With
`trace=True` every episode record also carries its per-cycle trace (`trace`: decision times,
true distances, actions, poses, finiteness) and the 100 Hz forward speed and water velocity
(`speed`), which pdfs_train.deployment turns into the deployment figures.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from pdfs_train.config import TaskConfig
from pdfs_train.envs import obs as O
from pdfs_train.envs.plant_runner import CycleSim
from pdfs_train.envs import tank_tasks
from pdfs_train.envs.task import c_eff, d_ref, gait_change, sample_tasks, terminal_goal
from pdfs_train.seeding import derive_seed, np_rng


class PlantVecEnv(gym.vector.VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, task: TaskConfig, seed: int = 0, flow: str | list[str] | None = None,
                 params=None, trace: bool = False):
        """flow: one FlowSpec string for every fish, or a list dealt out round-robin (fish i
        gets flow[i % len(flow)]); None: `task.flow`. params: PlantParams; None:
        `task.plant_file`'s (the shipped plant when that is empty)."""
        self.num_envs = int(num_envs)
        self.task = task
        self.alpha, self.beta = task.alpha_beta
        self.flow = task.flow if flow is None else flow
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (O.OBS_DIM,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._params = params if params is not None else task.plant_params()
        self.tank = task.distribution == "tank"
        self.trace = bool(trace)
        self._queue: dict | None = None
        self._seed(seed)
        self.episodes: list[dict] = []
        self.steps = 0

    def _seed(self, seed: int) -> None:
        self.seed_ = int(seed)
        self.rng = np_rng(seed, "plant-env-tasks")
        self.sim = CycleSim(self.num_envs, flow=self.flow, seed=derive_seed(seed, "plant-env"), params=self._params,
                            sensors=True)
        self.board = O.ObsV1Board(self.num_envs)
        n = self.num_envs
        self.target = np.zeros((n, 2)); self.horizon = np.ones(n); self.t0 = np.zeros(n)
        self.d0 = np.ones(n); self.dist = np.ones(n); self.pose0 = np.zeros((n, 3))
        self.ep_len = np.zeros(n, np.int64); self.ep_ret = np.zeros(n); self.e0 = np.zeros(n)
        self.dref = np.ones(n); self.start_tank = np.zeros((n, 3)); self.task_class = np.full(n, -1)
        self.traces: list[dict] = [_new_trace() for _ in range(n)]
        if self.trace:
            self.sim.log_speed()

    def queue_tasks(self, tasks: dict) -> None:
        """The next trials take these tasks (sample_tasks' columns) in order; once they are
        used up, tasks are drawn again."""
        self._queue = {k: np.asarray(v) for k, v in tasks.items()}
        self._qpos = 0

    def _tasks(self, k: int) -> dict:
        q = self._queue
        if q is None or self._qpos + k > len(q["horizon"]):
            self._queue = None
            return sample_tasks(k, self.task, self.rng)
        out = {key: v[self._qpos:self._qpos + k] for key, v in q.items()}
        self._qpos += k
        return out

    def _start(self, idx: np.ndarray) -> np.ndarray:
        """New trials for fish idx: rest at the origin, a task in the trial frame."""
        self.sim.reset(idx)
        tk = self._tasks(len(idx))
        pose = self.sim.pose()[idx]
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        tx = pose[:, 0] + c * tk["target_x"] - s * tk["target_y"]
        ty = pose[:, 1] + s * tk["target_x"] + c * tk["target_y"]
        self.target[idx] = np.stack([tx, ty], 1)
        self.horizon[idx] = tk["horizon"]
        t = self.sim.time()[idx]
        self.t0[idx] = t
        self.pose0[idx] = pose
        D = np.hypot(tk["target_x"], tk["target_y"])
        self.d0[idx] = D
        self.dref[idx] = d_ref(D, self.task)
        self.dist[idx] = D
        if self.tank:
            self.start_tank[idx] = tk["start"]
            self.task_class[idx] = tk["task_class"]
        self.ep_len[idx] = 0
        self.ep_ret[idx] = 0.0
        self.e0[idx] = self.sim.energy()[idx]
        self.board.reset(idx, self.target[idx], self.horizon[idx], t)
        self.sim.prime_tracker(idx, self.board)
        obs = self.board.decide(t, idx)
        if self.trace:
            self.sim.clear_speed_log(idx)
            for j, i in enumerate(idx.tolist()):
                self.traces[i] = _new_trace()
                _trace_append(self.traces[i], t[j], self.dist[i], np.zeros(3), pose[j], bool(np.isfinite(obs[j]).all()))
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._seed(seed)
        return self._start(np.arange(self.num_envs)), {}

    def reset_tensor(self) -> torch.Tensor:
        return torch.as_tensor(self.reset()[0])

    def step(self, actions):
        a = np.clip(np.asarray(actions, np.float64), -1.0, 1.0)
        n, c = self.num_envs, self.task
        # the change of gait from the previous decision (the board's a_prev, 0 at a trial start)
        change = gait_change(a, self.board.a_prev) if c.gait_change_penalty else None
        self.board.set_action(a)
        pose_old = self.sim.pose().copy()
        t_old = self.sim.time().copy()
        res = self.sim.run_cycle(a, self.board)
        pose_new, t_new = res.end_pose, res.end_time
        dist_new = np.hypot(self.target[:, 0] - pose_new[:, 0], self.target[:, 1] - pose_new[:, 1])
        r_goal = (self.dist - dist_new) / self.dref
        ce = c_eff(res.p_mean, res.u_mean, c)
        later = self.ep_len > 0                      # an episode's first decision has no previous gait
        self.ep_len += 1
        elapsed = t_new - self.t0
        term = elapsed >= self.horizon
        left = np.zeros(n, bool)
        if self.tank:
            left = tank_tasks.outside(tank_tasks.to_tank(pose_new[:, :2], self.pose0, self.start_tank), c) & ~term
            r_goal = r_goal + np.where(left, terminal_goal(dist_new, self.dref, c) - c.tank.wall_penalty, 0.0)
            term = term | left
        trunc = (self.ep_len >= c.max_cycles) & ~term
        frac = np.clip((self.t0 + self.horizon - t_old) / np.maximum(t_new - t_old, 1e-9), 0.0, 1.0)
        frac = np.where(left, 1.0, frac)
        xT = pose_old[:, 0] + frac * (pose_new[:, 0] - pose_old[:, 0])
        yT = pose_old[:, 1] + frac * (pose_new[:, 1] - pose_old[:, 1])
        e_T = np.hypot(self.target[:, 0] - xT, self.target[:, 1] - yT)
        e_pos = np.where(term, e_T, dist_new)
        r_goal = r_goal + np.where(term & ~left, terminal_goal(e_T, self.dref, c), 0.0)
        rew = self.alpha * r_goal - self.beta * ce
        if change is not None:
            rew = rew - c.gait_change_penalty * np.where(later, change, 0.0)
        self.ep_ret += rew
        self.dist = dist_new
        self.steps += n
        obs = self.board.decide(t_new)
        if self.trace:
            fin = np.isfinite(obs).all(1) & np.isfinite(pose_new).all(1) & np.isfinite(res.state).all(1)
            for i in range(n):
                _trace_append(self.traces[i], t_new[i], dist_new[i], a[i], pose_new[i], bool(fin[i]))
        done = term | trunc
        final_obs = obs.copy()
        if done.any():
            idx = np.nonzero(done)[0]
            energy = self.sim.energy()
            for i in idx:
                # energy up to the end of the last cycle, scaled to the horizon inside it
                e_cyc = res.energy_j[i]
                E = energy[i] - self.e0[i] - (1.0 - frac[i]) * e_cyc if term[i] else energy[i] - self.e0[i]
                D = float(np.hypot(xT[i] - self.pose0[i, 0], yT[i] - self.pose0[i, 1]))
                cot = E / (c.mass_kg * c.g * D) if D >= 0.01 else None
                self.episodes.append({"return": float(self.ep_ret[i]), "length": int(self.ep_len[i]),
                                      "e_pos": float(e_pos[i]), "success": bool(term[i] and not left[i] and e_pos[i] < c.success_radius),
                                      "terminated": bool(term[i]), "energy_j": float(E), "distance_m": D, "cot": cot,
                                      "horizon": float(self.horizon[i]), "d0": float(self.d0[i]),
                                      "target": [float(v) for v in (self.target[i] - self.pose0[i, :2])],
                                      "left_tank": bool(left[i])})
                if self.tank:
                    self.episodes[-1]["task_class"] = int(self.task_class[i])
                if self.trace:
                    tr = self.traces[i]
                    self.episodes[-1]["trace"] = {k: np.asarray(v) for k, v in tr.items()}
                    self.episodes[-1]["trace"]["t0"] = float(self.t0[i])
                    self.episodes[-1]["speed"] = np.asarray(self.sim.speed_log[i], float).reshape(-1, 3)
                    self.episodes[-1]["flow"] = self.sim.batch.flows[i].to_string()
            obs[idx] = self._start(idx)
        infos = {"final_obs": final_obs, "_final_obs": done}
        return obs, rew.astype(np.float32), term, trunc, infos

    def step_tensor(self, a: torch.Tensor):
        obs, rew, term, trunc, info = self.step(a.numpy())
        return (torch.as_tensor(obs), torch.as_tensor(rew), torch.as_tensor(term), torch.as_tensor(trunc),
                torch.as_tensor(info["final_obs"]))

    def pop_episodes(self) -> list[dict]:
        out, self.episodes = self.episodes, []
        return out


def _new_trace() -> dict:
    return {"t": [], "dist": [], "action": [], "pose": [], "finite": []}


def _trace_append(tr: dict, t, dist, action, pose, finite: bool) -> None:
    tr["t"].append(float(t)); tr["dist"].append(float(dist)); tr["action"].append(np.asarray(action, float).copy())
    tr["pose"].append(np.asarray(pose, float).copy()); tr["finite"].append(finite)
