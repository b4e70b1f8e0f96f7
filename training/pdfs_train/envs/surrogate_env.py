"""SurrogateVecEnv: N fish stepped one cycle per action through the partitioned surrogate, in
one torch tensor.

Per step: mode = c(a_t, a_t-1); x = [s_t, a_t-1, a_t] is routed to its mode's expert
(`Surrogate.predict_routed`); s_t+1 = clamp(s_t + ds, state range of the dataset); the pose is
integrated from the predicted body-frame increment. Reward and task: `pdfs_train.envs.task`.

Observations follow obs_v1 (`pdfs_train.envs.obs`) from a simple tracker model, since the
surrogate has no 1 kHz trajectory: each decision sees a fix received `age ~ U(0, 1/rate)` ago,
measured `latency` before that, placed on the cycle's straight-line motion and blurred by the
tracker noise; r_cyc and p_cyc are the predicted cycle means with small noise
(`ObsNoiseConfig`). Tracker dropouts are not modelled here (the plant environment has them).

Gymnasium: a `gymnasium.vector.VectorEnv` with same-step autoreset: when a sub-environment
ends, `step` returns the first observation of its next episode and puts the last one in
`infos["final_obs"]` (rows valid where `infos["_final_obs"]`). `step_tensor` is the same step
on torch tensors, used by the PPO loop. Episodes end with `terminated` at the horizon (t_left
is in the observation, so the end is part of the MDP) and with `truncated` at task.max_cycles.

Whole-tank tasks (`task.distribution = "tank"`): drawn by `pdfs_train.envs.task.sample_tasks`
(the plant environment's draw, from `np_rng(seed, "surrogate-env-tasks")`); an episode whose
fish crosses a tank wall ends there, terminated (`left_tank`), as on the plant.

Flows (`SurrogateFlowConfig`, config `surrogate_flow`): fish i lives in flows[i % len(flows)]
(pdfs_plant.flow's grammar and realisation, a new one per episode from `np_rng(seed,
"surrogate-env-flows")`, its times from the episode's start, its frame the trial frame as on
the plant). The surrogate predicts the motion through the water; the water carries the fish
with a drift velocity w that follows the water's velocity v(t) with a lag, dw/dt = (v - w) /
lag_s, w = 0 at an episode's start (the fish starts at rest over ground). Each cycle adds the
drift's displacement to the predicted pose, integrated in DRIFT_SUBSTEPS pieces (v held at each
piece's middle; the lag's exact solution within a piece). Still water for every fish is the
environment without flows, step for step.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from pdfs_plant.flow import FlowMix, FlowSpec, per_fish_specs
from pdfs_train.config import ObsNoiseConfig, SurrogateFlowConfig, TaskConfig
from pdfs_train.envs import obs as O
from pdfs_train.envs import tank_tasks
from pdfs_train.envs.task import c_eff, d_ref, gait_change, horizon_bounds, sample_tasks, terminal_goal
from pdfs_train.seeding import np_rng, torch_gen
from pdfs_train.surrogate.partitioned import Surrogate, integrate_pose

T_CYC_RANGE = (0.15, 1.5)
"""predicted cycle durations are clamped here (s): 1/5 Hz .. 1/1 Hz with transients"""
DRIFT_SUBSTEPS = 4
"""pieces per cycle in which the flow's drift is integrated"""


class SurrogateVecEnv(gym.vector.VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, surrogate: Surrogate, num_envs: int, task: TaskConfig,
                 obs_noise: ObsNoiseConfig | None = None, seed: int = 0,
                 flow: SurrogateFlowConfig | None = None):
        self.sur = surrogate.eval()
        self.num_envs = int(num_envs)
        self.task = task
        self.noise = obs_noise or ObsNoiseConfig()
        self.alpha, self.beta = task.alpha_beta
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (O.OBS_DIM,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        fields = list(surrogate.meta["state_fields"])
        self.ns = len(fields)
        self.i_u, self.i_p, self.i_t, self.i_r = (fields.index(k) for k in ("u_mean", "p_mean", "t_cyc", "r_mean"))
        self.s0 = torch.as_tensor(np.asarray(surrogate.meta["s0"], np.float32))
        self.lo = surrogate.state_lo.float() if surrogate.state_lo is not None else None
        self.hi = surrogate.state_hi.float() if surrogate.state_hi is not None else None
        self.flow_cfg = flow or SurrogateFlowConfig()
        self.flow = None
        self._seed(seed)
        self._fix_sd = torch.tensor([self.noise.tracker_noise_m, self.noise.tracker_noise_m, self.noise.tracker_noise_yaw])
        n = self.num_envs
        self.s = self.s0.repeat(n, 1)
        self.a_prev = torch.zeros(n, 3)
        self.pose = torch.zeros(n, 3)
        self.t = torch.zeros(n)
        self.horizon = torch.ones(n)
        self.target = torch.zeros(n, 2)
        self.d0 = torch.ones(n)
        self.dref = torch.ones(n)
        self.start_tank = np.zeros((n, 3))
        self.drift = np.zeros((n, 2))
        """the water's carry of each fish (trial frame, m/s): see the module docstring"""
        self.dist = torch.ones(n)
        self.fix = torch.zeros(n, 3)
        self.fix_t = torch.zeros(n)
        self.ep_len = torch.zeros(n, dtype=torch.long)
        self.ep_ret = torch.zeros(n)
        self.ep_energy = torch.zeros(n)
        self.episodes: list[dict] = []
        """finished episodes since the last `pop_episodes()`: return, length, e_pos, ..."""
        self.steps = 0

    def _seed(self, seed: int) -> None:
        self.gen = torch_gen(seed, "surrogate-env")
        self.task_rng = np_rng(seed, "surrogate-env-tasks")
        specs = per_fish_specs(list(self.flow_cfg.flows), self.num_envs)
        if isinstance(specs, FlowSpec):
            specs = [specs] * self.num_envs
        if all(sp.is_still and sp.gust_frac is None for sp in specs):
            self.flow = None
        else:
            self.flow_rng = np_rng(seed, "surrogate-env-flows")
            self.flow = FlowMix(specs, [self._flow_stream() for _ in range(self.num_envs)])

    def _flow_stream(self) -> np.random.Generator:
        return np.random.default_rng(int(self.flow_rng.integers(0, 2**63)))

    # ---- tasks ------------------------------------------------------------------------------
    def _new_tasks(self, idx: torch.Tensor) -> None:
        k = idx.numel()
        if k == 0:
            return
        c, g = self.task, self.gen
        if c.distribution == "tank":
            tk = sample_tasks(k, c, self.task_rng)
            d = torch.as_tensor(tk["target_x"], dtype=torch.float32)
            lat = torch.as_tensor(tk["target_y"], dtype=torch.float32)
            D = torch.hypot(d, lat)
            self.horizon[idx] = torch.as_tensor(tk["horizon"], dtype=torch.float32)
            self.start_tank[idx.numpy()] = tk["start"]
        else:   # the `ahead` draw, from the torch generator as ever (the shipped policy's stage 1)
            d = c.dist_min + (c.dist_max - c.dist_min) * torch.rand(k, generator=g)
            lat = (2 * torch.rand(k, generator=g) - 1) * c.lateral_max
            D = torch.hypot(d, lat)
            lo, hi = horizon_bounds(D.numpy().astype(np.float64), c)
            lo, hi = torch.as_tensor(lo, dtype=torch.float32), torch.as_tensor(hi, dtype=torch.float32)
            self.horizon[idx] = lo + (hi - lo) * torch.rand(k, generator=g)
        self.target[idx] = torch.stack([d, lat], 1)
        self.d0[idx] = D
        self.dref[idx] = d_ref(D, c, xp=torch)
        self.dist[idx] = D
        self.s[idx] = self.s0
        self.a_prev[idx] = 0.0
        self.pose[idx] = 0.0
        self.t[idx] = 0.0
        if self.flow is not None:
            ix = idx.numpy()
            self.drift[ix] = 0.0
            self.flow.redraw(ix, [self._flow_stream() for _ in range(k)])
        self.ep_len[idx] = 0
        self.ep_ret[idx] = 0.0
        self.ep_energy[idx] = 0.0

    def _first_obs(self, idx: torch.Tensor) -> torch.Tensor:
        k = idx.numel()
        nz = self.noise
        age = torch.rand(k, generator=self.gen) / nz.tracker_rate_hz
        fix = self.pose[idx] + torch.randn(k, 3, generator=self.gen) * torch.tensor(
            [nz.tracker_noise_m, nz.tracker_noise_m, nz.tracker_noise_yaw])
        self.fix[idx] = fix
        self.fix_t[idx] = -age
        fwd, lat = O.target_body(self.target[idx, 0], self.target[idx, 1], fix[:, 0], fix[:, 1], fix[:, 2])
        z = torch.zeros(k)
        return O.assemble(fwd, lat, z, z, z, self.horizon[idx], z, torch.zeros(k, 3), z, age)

    # ---- gymnasium API --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._seed(seed)
        idx = torch.arange(self.num_envs)
        self._new_tasks(idx)
        obs = self._first_obs(idx)
        return obs.numpy(), {}

    def step(self, actions):
        obs, rew, term, trunc, final_obs = self.step_tensor(torch.as_tensor(np.asarray(actions), dtype=torch.float32))
        done = (term | trunc).numpy()
        infos = {"final_obs": final_obs.numpy(), "_final_obs": done}
        return obs.numpy(), rew.numpy(), term.numpy(), trunc.numpy(), infos

    def reset_tensor(self) -> torch.Tensor:
        idx = torch.arange(self.num_envs)
        self._new_tasks(idx)
        return self._first_obs(idx)

    # ---- the step ---------------------------------------------------------------------------
    @torch.no_grad()
    def step_tensor(self, a: torch.Tensor):
        """(obs, reward, terminated, truncated, final_obs); final_obs rows are meaningful
        where terminated | truncated (elsewhere they equal obs)."""
        n, ns, c, nz, g = self.num_envs, self.ns, self.task, self.noise, self.gen
        a = a.clamp(-1.0, 1.0)
        mode = self.sur.modes(a, self.a_prev)
        d = self.sur.predict_routed(torch.cat([self.s, self.a_prev, a], 1), mode)
        s_new = self.s + d[:, :ns]
        if self.lo is not None:
            s_new = torch.maximum(torch.minimum(s_new, self.hi), self.lo)
        t_cyc = s_new[:, self.i_t].clamp(*T_CYC_RANGE)
        s_new[:, self.i_t] = t_cyc
        pose_old = self.pose
        pose_new = integrate_pose(pose_old, d[:, ns:ns + 3])
        t_old = self.t
        t_new = t_old + t_cyc
        if self.flow is not None:
            pose_new[:, :2] += self._drift_over(t_old.numpy().astype(np.float64), t_cyc.numpy().astype(np.float64),
                                                pose_old[:, 0].numpy().astype(np.float64))
        # reward
        dist_new = torch.hypot(self.target[:, 0] - pose_new[:, 0], self.target[:, 1] - pose_new[:, 1])
        r_goal = (self.dist - dist_new) / self.dref
        p_mean = s_new[:, self.i_p]
        ce = c_eff(p_mean, s_new[:, self.i_u], c, xp=torch)
        later = self.ep_len > 0                      # an episode's first decision has no previous gait
        self.ep_len += 1
        term = t_new >= self.horizon
        left = torch.zeros(n, dtype=torch.bool)
        if c.distribution == "tank":
            pos = tank_tasks.to_tank(pose_new[:, :2].numpy().astype(np.float64), np.zeros((n, 3)), self.start_tank)
            left = torch.as_tensor(tank_tasks.outside(pos, c)) & ~term
            r_goal = r_goal + torch.where(left, terminal_goal(dist_new, self.dref, c, xp=torch) - c.tank.wall_penalty,
                                          torch.zeros(n))
        trunc = (self.ep_len >= c.max_cycles) & ~term & ~left
        e_pos = dist_new
        if bool(term.any()):
            frac = ((self.horizon - t_old) / (t_new - t_old)).clamp(0.0, 1.0)
            xT = pose_old[:, 0] + frac * (pose_new[:, 0] - pose_old[:, 0])
            yT = pose_old[:, 1] + frac * (pose_new[:, 1] - pose_old[:, 1])
            e_T = torch.hypot(self.target[:, 0] - xT, self.target[:, 1] - yT)
            e_pos = torch.where(term, e_T, dist_new)
            r_goal = r_goal + torch.where(term, terminal_goal(e_T, self.dref, c, xp=torch), torch.zeros(n))
        term = term | left
        rew = self.alpha * r_goal - self.beta * ce
        if c.gait_change_penalty:
            rew = rew - c.gait_change_penalty * torch.where(later, gait_change(a, self.a_prev), torch.zeros(n))
        self.ep_ret += rew
        self.ep_energy += p_mean * t_cyc
        # observation at the new decision
        age = torch.rand(n, generator=g) / nz.tracker_rate_hz
        eps = torch.randn(n, 5, generator=g)
        back = (nz.tracker_latency_s + age) / t_cyc
        motion = torch.cat([pose_new[:, :2] - pose_old[:, :2], d[:, ns + 2:ns + 3]], 1)   # this cycle's motion
        fix = torch.addcmul(pose_new, back[:, None], motion, value=-1.0).addcmul_(eps[:, :3], self._fix_sd)
        fix_t = t_new - age
        u, v = O.fix_velocity(fix[:, 0], fix[:, 1], fix[:, 2], self.fix[:, 0], self.fix[:, 1], fix_t, self.fix_t,
                              torch.ones(n, dtype=torch.bool))
        fwd, lat = O.target_body(self.target[:, 0], self.target[:, 1], fix[:, 0], fix[:, 1], fix[:, 2])
        r_obs = s_new[:, self.i_r] + nz.gyro_noise * eps[:, 3]
        p_obs = p_mean * (1 + nz.power_noise_frac * eps[:, 4])
        obs = O.assemble(fwd, lat, u, v, r_obs, O.time_left(self.horizon, t_new), p_obs, a, t_cyc, age)
        # commit
        self.s, self.pose, self.t, self.a_prev, self.dist = s_new, pose_new, t_new, a, dist_new
        self.fix, self.fix_t = fix, fix_t
        self.steps += n
        done = term | trunc
        final_obs = obs
        if bool(done.any()):
            idx = done.nonzero(as_tuple=True)[0]
            cols = torch.stack([self.ep_ret[idx], self.ep_len[idx].float(), e_pos[idx], term[idx].float(),
                                self.ep_energy[idx], self.horizon[idx], self.d0[idx], left[idx].float()], 1).tolist()
            for ret, ln, ep, te, en, hz, d0, lt in cols:
                self.episodes.append({"return": ret, "length": int(ln), "e_pos": ep,
                                      "success": bool(te and not lt and ep < c.success_radius), "terminated": bool(te),
                                      "energy_j": en, "horizon": hz, "d0": d0, "left_tank": bool(lt)})
            final_obs = obs.clone()
            self._new_tasks(idx)
            obs[idx] = self._first_obs(idx)
        return obs, rew, term, trunc, final_obs

    def _drift_over(self, t0: np.ndarray, dt: np.ndarray, x: np.ndarray) -> torch.Tensor:
        """(n, 2) displacement the water gives each fish over [t0, t0 + dt], advancing the drift
        velocity (module docstring); x: the fish's trial-frame x (a jet plume's place)."""
        tau = self.flow_cfg.lag_s
        h = dt / DRIFT_SUBSTEPS
        decay = np.exp(-h / tau)[:, None]
        keep = (tau * (1.0 - np.exp(-h / tau)))[:, None]
        disp = np.zeros_like(self.drift)
        for j in range(DRIFT_SUBSTEPS):
            v = self.flow.velocity(t0 + (j + 0.5) * h, None, x)
            disp += v * h[:, None] + (self.drift - v) * keep
            self.drift = v + (self.drift - v) * decay
        return torch.as_tensor(disp, dtype=torch.float32)

    def pop_episodes(self) -> list[dict]:
        out, self.episodes = self.episodes, []
        return out


__all__ = ["SurrogateVecEnv", "T_CYC_RANGE"]
