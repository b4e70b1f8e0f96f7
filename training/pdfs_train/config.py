"""The one typed training configuration (`TrainConfig`) and its named presets.

Every artifact of a run carries `TrainConfig.to_dict()`: the dataset file, the surrogate
checkpoint, every policy checkpoint (contracts.md 6, `config`) and `report.json`.

Named configurations: `quick` (the whole chain in a few minutes on a 2-core machine, used by
the tests), `full` (the paper-scale run; since issue 15 on the `euler` plant with a sharded
refinement) and `full_implicitfast` (`full` as it was when it produced the shipped policy in
`models/`). A FILE (JSON or TOML) holds a nested mapping with the same sections as
`TrainConfig`; an optional top-level `base = "quick" | "full" | "full_implicitfast"` names the
preset it modifies (default `full`); only the fields it names change. Unknown sections or
fields are errors that name them.

Nothing here imports torch.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CONFIG_SCHEMA = "pdfs-train-config-1"


class ConfigError(ValueError):
    """A configuration value or file is wrong; the message names the field."""


@dataclass
class DatasetConfig:
    """Cycle-level transitions from the reference plant (`pdfs_train.dataset`)."""

    n_episodes: int = 480
    """episodes recorded; the split into train/val/test is by episode"""
    cycles_per_episode: int = 48
    """decisions (cycles) per episode; each gives one transition (s_t, a_t, s_t+1)"""
    n_fish: int = 24
    """fish simulated at once (one PlantBatch); episodes are recorded in groups of n_fish"""
    p_hold_freq: float = 0.4
    """probability that a cycle keeps the previous frequency command (mode `const`)"""
    p_small_switch: float = 0.3
    """probability of a small frequency switch, |delta a0| in (tol, 0.3]; the rest are
    jumps to a uniform new frequency (large switches of both signs)"""
    p_amp_change: float = 0.3
    """probability per cycle that the amplitude command is redrawn"""
    p_steer_change: float = 0.3
    """probability per cycle that the steering command is redrawn"""
    steer_scale: float = 1.0
    """steering draws are uniform in [-steer_scale, steer_scale] (act_v1 units)"""
    flow_fraction: float = 0.0
    """fraction of episodes run under a flow perturbation drawn from `flow_specs`"""
    flow_specs: tuple[str, ...] = ("lateral=0.2", "inflow=0.05,gust=0.2", "jet=3:1.5")
    """FlowSpec strings (docs/plant.md) for the perturbed episodes"""
    split: tuple[float, float, float] = (0.70, 0.15, 0.15)
    """train / validation / test fractions of the episodes"""


@dataclass
class SurrogateConfig:
    """Partitioned residual-MLP surrogate (paper Table 1 and appendix A)."""

    depth: int = 3
    """residual blocks n"""
    hidden: int = 256
    """hidden width d_h"""
    dropout: float = 0.1
    ln_eps: float = 1e-5
    lr: float = 1e-3
    weight_decay: float = 1e-5
    batch_size: int = 64
    patience: int = 30
    """early stopping: epochs without validation-loss improvement"""
    max_epochs: int = 400
    """hard cap on epochs (the paper has none; a run must end)"""
    loss_mse_weight: float = 0.7
    loss_mae_weight: float = 0.3
    mode_tol: float = 0.05
    """mode classifier tolerance on |a0_t - a0_t-1| (act_v1 units; 0.05 = 0.1 Hz)"""
    drift_k: tuple[int, ...] = (1, 5, 10, 20)
    """horizons K (cycles) for the Drift(K) rollout metric"""
    global_baselines: bool = True
    """also train the global MLP and global residual MLP over all modes (ablation)"""
    lr_schedule: str = "constant"
    """`constant` (the paper's Adam at lr) or `cosine` (lr annealed to 0 over max_epochs of
    each network's own mini-batches; early stopping still ends a network sooner)"""
    threads: int = 1
    """torch intra-op threads of the surrogate fit alone (the other stages keep torch_threads)"""


@dataclass
class PPOConfig:
    """PPO hyperparameters (CleanRL ppo_continuous_action semantics).

    The defaults are the paper's Table 3 surrogate column; `PPOConfig.cfd()` is the CFD column
    (used for the refinement on the reference plant).
    """

    num_envs: int = 64
    """environments stepped together (one tensor)"""
    num_steps: int = 32
    """steps per environment per rollout; num_envs * num_steps = steps per update (2048)"""
    minibatch_size: int = 64
    update_epochs: int = 10
    lr: float = 3e-4
    anneal_lr: bool = True
    """linear learning-rate decay to 0 over the phase's updates"""
    gamma: float = 0.995
    gae_lambda: float = 0.98
    clip_coef: float = 0.20
    clip_vloss: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    norm_adv: bool = True
    target_kl: float | None = None
    init_log_std: float = 0.0
    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    clip_reward: float = 10.0
    total_steps: int = 2_000_000
    """environment steps (cycles) of this phase"""
    kernel: str = "c"
    """mini-batch update implementation: `c` (ppo/csrc/ppo_step.c, built on first use; falls
    back to `autograd` with a logged warning where no C compiler works) or `autograd` (the
    same loss through torch autograd, the oracle the C kernel is tested against; several
    times slower); both compute the same loss gradient, clipping and Adam step"""

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @classmethod
    def surrogate(cls, **kw: Any) -> "PPOConfig":
        """Table 3, surrogate column."""
        return cls(**kw)

    @classmethod
    def cfd(cls, **kw: Any) -> "PPOConfig":
        """Table 3, CFD column: 512 steps per update, minibatch 32, lr 1e-4, clip 0.15,
        entropy 0.005, gamma 0.995, lambda 0.95, value coef 0.5."""
        base = dict(num_envs=16, num_steps=32, minibatch_size=32, lr=1e-4, clip_coef=0.15,
                    ent_coef=0.005, gamma=0.995, gae_lambda=0.95, vf_coef=0.5)
        base.update(kw)
        return cls(**base)


TASK_CLASSES = ("ahead", "beside", "behind", "near_slow", "station")
"""The whole tank's task classes (`task.distribution = "tank"`, envs/tank_tasks.py), in the
order their integer index follows (an episode record's `task_class`)."""


@dataclass
class TankConfig:
    """The whole-tank task distribution (`task.distribution = "tank"`; envs/tank_tasks.py).

    The tank is a rectangle, its frame's origin at its centre, +x along its length. A task is
    a start pose inside the tank (a margin from every wall), a target in the start's trial
    frame (bearing and distance) that is inside the tank too, and a horizon. Classes, by the
    target's bearing b from the start heading and its distance D: `ahead` |b| <= 45 deg,
    `beside` 45 < |b| <= 135 deg, `behind` |b| > 135 deg (each D in [dist_near, dist_max]),
    `near_slow` (any bearing, D in [near_min, dist_near], horizons long enough that the mean
    speed needed is below the slowest cruise), `station` (D = 0: the target is the start
    pose)."""

    size: tuple[float, float] = (4.0, 3.0)
    """tank length (x) and width (y), m"""
    margin: float = 0.3
    """the start pose and the target are at least this far from every wall, m"""
    dist_near: float = 0.5
    """near_slow targets lie within this distance, the far classes beyond it, m"""
    dist_max: float = 2.5
    """the far classes' largest target distance, m"""
    near_min: float = 0.05
    """near_slow's smallest target distance, m"""
    horizon_min: float = 5.0
    horizon_max: float = 30.0
    """horizons, s (every class)"""
    class_weights: dict[str, float] = field(
        default_factory=lambda: {"ahead": 0.2, "beside": 0.2, "behind": 0.2, "near_slow": 0.2, "station": 0.2})
    """draw probability of each class (normalised; 0 leaves a class out); the keys are
    TASK_CLASSES"""
    turn_rate: float = 0.5
    """rad/s: a far task's horizon is at least D / feasible_speed[1] + |b| / turn_rate (time to
    turn to the bearing, then swim at the top of the feasible speeds)"""
    wall_penalty: float = 1.0
    """subtracted from r_goal when an episode ends because the fish left the tank"""
    ahead_tasks_share: float = 0.0
    """share of the training draws (not an evaluation's stratified draw) that take their target
    and horizon from the `ahead` distribution's own fields instead (task.dist_min..dist_max,
    lateral_max, horizon_min..horizon_max: section 4's tasks, the shipped policy's), placed in
    the tank like any other task and counted as class `ahead`; against forgetting those tasks
    while learning the rest of the tank. 0 = off (the draw is then what it was before)"""


@dataclass
class TaskConfig:
    """Time-constrained point-to-point task and reward (paper eq. 11)."""

    distribution: str = "ahead"
    """`ahead`: the fields below (targets dist_min..dist_max ahead, within lateral_max, the
    shipped policy's tasks); `tank`: the whole tank (`tank`, envs/tank_tasks.py)"""
    tank: TankConfig = field(default_factory=TankConfig)
    """the whole-tank distribution's settings (read when distribution = "tank")"""
    d_ref_min: float = 0.2
    """the progress reward and the terminal error are divided by max(D0, d_ref_min) (D0 the
    start distance; 0 when holding station); below every `ahead` distance, so those tasks'
    reward is D0's"""

    dist_min: float = 0.5
    """target distance ahead of the start, m (trial frame +x)"""
    dist_max: float = 2.0
    lateral_max: float = 0.3
    """lateral target offset bound, m (uniform in [-lateral_max, lateral_max])"""
    horizon_min: float = 5.0
    """horizon T, s"""
    horizon_max: float = 20.0
    feasible_speed: tuple[float, float] = (0.035, 0.36)
    """horizons are drawn so that the mean speed needed, distance / T, lies in this range
    (m/s) as well as in [horizon_min, horizon_max]: the plant cruises at 0.105-0.455 m/s
    (docs/plant.md, sweep table) and needs about a second to get going, so a mean above
    0.8 of the top cruise is not reachable; below 0.035 m/s a task is mostly waiting"""
    success_radius: float = 0.10
    """success: e_pos < success_radius at T"""
    swim_mode: str = "I"
    """`I` (goal first) or `II` (energy first): selects (alpha, beta) below"""
    swim_modes: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {"I": (1.0, 0.002), "II": (1.0, 0.02)})
    """(alpha, beta) of r = alpha r_goal - beta c_eff for each swim mode"""
    gait_change_penalty: float = 0.0
    """subtracted from the reward of every decision but an episode's first:
    gait_change_penalty * ((a0_t - a0_t-1)^2 + (a1_t - a1_t-1)^2), the change of the frequency
    and amplitude commands (act_v1 units) from the previous decision; against a gait that
    chatters from cycle to cycle (docs/results.md 9, `chatter`). Steering is free. 0 = off"""
    terminal_bonus: float = 1.0
    """r_goal at T: + terminal_bonus * max(0, 1 - e_pos / (2 success_radius))"""
    terminal_error_weight: float = 1.0
    """r_goal at T: - terminal_error_weight * e_pos / d0 (d0 the start distance)"""
    u_min: float = 0.05
    """c_eff = P / (m g max(U, u_min)): guards small and negative forward speeds, m/s"""
    ceff_max: float = 20.0
    """c_eff is clipped to this (a stalled fish would otherwise dominate the return)"""
    max_cycles: int = 200
    """time-limit truncation (bootstrapped), a cap above any horizon at 5 Hz (100 cycles)"""
    flow: str = ""
    """FlowSpec string for the plant environment ("" = still water)"""
    plant_file: str = ""
    """PlantParams overrides TOML for the plant environment and the dataset ("" = the shipped
    plant), e.g. the fitted fish `pdfs plant fit` wrote (docs/plant.md, "Fitting the plant to a
    fish"); a relative path is taken from the working directory"""
    integrator: str = ""
    """MuJoCo integrator of the plant environments and the dataset: "" keeps the plant's own
    (fish.xml's `implicitfast`, or what `plant_file` sets), `euler` is the cheaper step
    (docs/plant.md, Integrator: 1.6x the plant's speed, the calibration table within one unit
    of its last digit); the `full` preset uses `euler` since issue 15"""
    mass_kg: float = 1.4839
    g: float = 9.81

    def plant_params(self):
        """The PlantParams of `plant_file` with `integrator` applied (None: the shipped plant
        as it is)."""
        params = None
        if self.plant_file:
            from pdfs_plant.overrides import load_overrides

            params = load_overrides(self.plant_file).params()
        if self.integrator:
            from pdfs_plant.params import PlantParams

            params = dataclasses.replace(params if params is not None else PlantParams(), integrator=self.integrator)
        return params

    @property
    def alpha_beta(self) -> tuple[float, float]:
        if self.swim_mode not in self.swim_modes:
            raise ConfigError(f"task.swim_mode '{self.swim_mode}' is not one of {sorted(self.swim_modes)}")
        a, b = self.swim_modes[self.swim_mode]
        return float(a), float(b)


@dataclass
class ObsNoiseConfig:
    """Observation model of the surrogate environment (the plant env uses the real
    Tracker / ImuModel). Defaults match the plant's Tracker and ImuModel defaults."""

    tracker_noise_m: float = 0.002
    tracker_noise_yaw: float = 0.01
    tracker_latency_s: float = 0.03
    tracker_rate_hz: float = 50.0
    gyro_noise: float = 0.01
    """std of the cycle-mean gyro z error, rad/s"""
    power_noise_frac: float = 0.01
    """relative std of the cycle-mean power"""


@dataclass
class SurrogateFlowConfig:
    """Flows on the surrogate (stage 1 and the refinement's surrogate iterations): the surrogate
    knows only still water, so a flow is added to the motion it predicts as a drift of the fish
    with the water. The plant's forces act on the velocity relative to the water, so a fish in a
    uniform current swims as in still water and is carried along, after a lag: a fish at rest
    over ground takes up the water's velocity with a time constant `lag_s`. On the plant that
    constant is the fish's own speed relaxation and depends on the gait (a 12 s inflow=0.05
    trial fitted by least squares: 0.6 s at 4 Hz / 30 deg, 1.6 s at 2 Hz / 20 deg, 7.6 s at
    1 Hz / 10 deg; 2.2 s across the current at 2 Hz / 20 deg); one constant for every gait is
    the approximation made here (docs/training.md). Observations see the drift through the
    tracker, as on the plant; the power and the cycle (the surrogate's) do not change."""

    flows: tuple[str, ...] = ("",)
    """FlowSpec strings dealt out to the surrogate fish round-robin (fish i gets
    flows[i % len(flows)], a new realisation every episode, times from the episode's start);
    ("",) = still water, the surrogate as it was"""
    lag_s: float = 1.5
    """time constant (s) of the drift velocity's approach to the water's"""


@dataclass
class RefineConfig:
    """Stage 2: Algorithm 2 (surrogate PPO iterations with plant fine-tuning every K)."""

    rounds: int = 6
    """outer iterations; each runs k_surrogate_iters surrogate updates, then plant_steps"""
    k_surrogate_iters: int = 2
    """K: surrogate PPO updates between two plant fine-tuning phases (0: plant only)"""
    plant_steps: int = 4096
    """N_c: plant cycles collected (and trained on) per round"""
    flows: tuple[str, ...] = ("",)
    """FlowSpec strings for the plant fish, dealt out round-robin (fish i gets
    flows[i % len(flows)]; at most ppo_refine.num_envs of them); ("",) is still water. The
    paper augments training with random inflow fields (appendix D); this is that augmentation
    on the plant, with flow sizes other than the evaluation's"""
    plant_shards: int = 1
    """the plant fish as this many independent environments (each its own seed), which
    `--workers` steps in parallel; 1 is one environment as before. The fish's episodes depend
    on this number, never on the number of workers (envs/sharded_plant_env.py)"""


@dataclass
class EvalConfig:
    episodes: int = 64
    """task draws per evaluation condition"""
    flows: tuple[str, ...] = ("", "lateral=0.2", "inflow=0.05,gust=0.2", "jet=3:1.5")
    """conditions: still water and the paper's three perturbations"""
    seed_offset: int = 10_000
    """evaluation tasks use seed + seed_offset (never the training draws)"""
    tasks: str = "train"
    """`train`: the training config's own task distribution (`episodes` draws per condition);
    `tank`: the whole tank (task.tank's settings), `episodes_per_class` trials of each class
    per condition, with the figures per class and the deployment figures (docs/results.md)"""
    episodes_per_class: int = 52
    """tank evaluation: trials per task class and condition (52: a success rate's standard
    error is at most 0.5 / sqrt(52) = 0.069)"""
    controllers: tuple[str, ...] = ("policy", "policy_int8", "fixed_gait", "pid")
    """which controllers to evaluate (policy_int8 needs the export stage's policy.bin, run by the
    int8 reference: the board's arithmetic)"""


@dataclass
class SelectConfig:
    """Which seed `pdfs train all --seeds` keeps (pdfs_train.multiseed, pdfs_train.validation)."""

    rule: str = "validation"
    """`validation`: the highest success of the seed's refined policy (float, deterministic) on
    held-out validation trials on the plant, ties by the lower median e_pos, then the lower
    seed; `plant`: the refinement's last-round plant success, then its plant return, then the
    lower seed (the only rule before 2026-12-25: a training figure of the stochastic policy,
    which cannot compare runs of different settings; docs/results.md 9)"""
    episodes_per_class: int = 16
    """validation tasks per class and flow when `eval.tasks = "tank"`"""
    episodes: int = 64
    """validation tasks per flow otherwise (the config's task distribution)"""
    flows: tuple[str, ...] = ()
    """conditions; () = the evaluation's `eval.flows`"""
    seed_offset: int = 30_000
    """the validation tasks come from seed + seed_offset on a stream of their own (never the
    training's or the evaluation's)"""


@dataclass
class CompareConfig:
    """The Table 2 question: PPO on the reference plant alone, to the same success criterion."""

    criterion_success: float = 0.5
    """success rate (finished training episodes of one update, stochastic policy) that counts
    as reaching the task"""
    plant_only_steps: int = 200_000
    """budget of plant cycles for PPO from scratch on the plant"""
    plant_only_envs: int = 16
    """plant fish stepped together; steps per update = plant_only_envs * ppo.num_steps * 2048 /
    (ppo.num_envs * ppo.num_steps), i.e. the stage-1 batch of 2048"""


@dataclass
class TrainConfig:
    name: str = "full"
    seed: int = 0
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig.surrogate)
    """stage 1 (surrogate) PPO"""
    ppo_refine: PPOConfig = field(default_factory=PPOConfig.cfd)
    """stage 2 (plant) PPO"""
    refine: RefineConfig = field(default_factory=RefineConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    obs_noise: ObsNoiseConfig = field(default_factory=ObsNoiseConfig)
    surrogate_flow: SurrogateFlowConfig = field(default_factory=SurrogateFlowConfig)
    """flows on the surrogate fish (stage 1 and the refinement's surrogate iterations)"""
    eval: EvalConfig = field(default_factory=EvalConfig)
    select: SelectConfig = field(default_factory=SelectConfig)
    """the multi-seed choice (`pdfs train all --seeds`); training never reads it"""
    compare: CompareConfig = field(default_factory=CompareConfig)
    torch_threads: int = 1
    """torch intra-op threads; 1 on a shared machine (threads that wait on each other stall)"""
    init_policy: str = ""
    """a policy checkpoint (pdfs-ckpt-1, e.g. a run's policy_pretrain.pt) that stage 1 starts
    from instead of a fresh network: its actor, critic, exploration std and observation
    normaliser (Adam, the reward scaler and the learning-rate schedule start afresh); "" = a
    fresh network from the seed. A curriculum: the whole tank started from a policy of the
    ahead tasks. A relative path is taken from the working directory"""

    # ---- serialisation -------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["schema"] = CONFIG_SCHEMA
        return _lists(d)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        d = dict(d)
        d.pop("schema", None)
        d.pop("base", None)
        return _build(cls, d, "")

    def validate(self) -> "TrainConfig":
        _check(self)
        return self


def _lists(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _lists(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_lists(v) for v in x]
    return x


def _build(cls: type, d: dict[str, Any], where: str):
    if not isinstance(d, dict):
        raise ConfigError(f"config section '{where or 'top'}' must be a mapping, got {type(d).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ConfigError(f"unknown config field(s) {', '.join(where + k for k in unknown)}; "
                          f"known in '{where or 'top'}': {', '.join(sorted(fields))}")
    kw = {}
    defaults = cls()
    for name, value in d.items():
        cur = getattr(defaults, name)
        if dataclasses.is_dataclass(cur):
            kw[name] = _build(type(cur), value, f"{where}{name}.")
        elif isinstance(cur, tuple):
            kw[name] = tuple(value)
        elif isinstance(cur, dict):
            kw[name] = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
        elif isinstance(cur, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"config field {where}{name} must be true or false, got {value!r}")
            kw[name] = value
        elif isinstance(cur, int) and not isinstance(cur, bool):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
                raise ConfigError(f"config field {where}{name} must be an integer, got {value!r}")
            kw[name] = int(value)
        elif isinstance(cur, float) or cur is None:
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise ConfigError(f"config field {where}{name} must be a number, got {value!r}")
            kw[name] = None if value is None else float(value)
        else:
            kw[name] = value
    # merge onto the defaults of this section
    return dataclasses.replace(defaults, **kw)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k not in ("swim_modes", "class_weights"):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _check(c: TrainConfig) -> None:
    def need(ok: bool, msg: str) -> None:
        if not ok:
            raise ConfigError(msg)

    ds = c.dataset
    need(ds.n_episodes >= 7, "dataset.n_episodes must be >= 7 (the 70/15/15 split needs episodes in each part)")
    need(ds.cycles_per_episode >= 2, "dataset.cycles_per_episode must be >= 2")
    need(ds.n_fish >= 1, "dataset.n_fish must be >= 1")
    need(len(ds.split) == 3 and abs(sum(ds.split) - 1.0) < 1e-9 and min(ds.split) > 0,
         "dataset.split must be three positive fractions summing to 1")
    need(0 <= ds.flow_fraction <= 1, "dataset.flow_fraction must be in [0, 1]")
    for p in ("p_hold_freq", "p_small_switch", "p_amp_change", "p_steer_change"):
        need(0 <= getattr(ds, p) <= 1, f"dataset.{p} must be in [0, 1]")
    need(ds.p_hold_freq + ds.p_small_switch <= 1, "dataset.p_hold_freq + p_small_switch must be <= 1")
    s = c.surrogate
    need(s.depth >= 1 and s.hidden >= 1, "surrogate.depth and surrogate.hidden must be >= 1")
    need(0 <= s.dropout < 1, "surrogate.dropout must be in [0, 1)")
    need(s.batch_size >= 1 and s.patience >= 1 and s.max_epochs >= 1,
         "surrogate.batch_size, patience and max_epochs must be >= 1")
    need(0 < s.mode_tol < 1, "surrogate.mode_tol must be in (0, 1) (act_v1 units)")
    need(s.lr > 0, "surrogate.lr must be > 0")
    need(s.lr_schedule in ("constant", "cosine"),
         f"surrogate.lr_schedule must be 'constant' or 'cosine', got '{s.lr_schedule}'")
    need(s.threads >= 1, "surrogate.threads must be >= 1")
    for name in ("ppo", "ppo_refine"):
        p: PPOConfig = getattr(c, name)
        need(p.num_envs >= 1 and p.num_steps >= 1, f"{name}.num_envs and num_steps must be >= 1")
        need(p.minibatch_size >= 2 and p.batch_size % p.minibatch_size == 0,
             f"{name}.minibatch_size must be >= 2 and divide num_envs * num_steps = {p.batch_size}")
        need(0 < p.gamma <= 1 and 0 <= p.gae_lambda <= 1, f"{name}.gamma in (0, 1], gae_lambda in [0, 1]")
        need(p.kernel in ("c", "autograd"), f"{name}.kernel must be 'c' or 'autograd', got '{p.kernel}'")
        need(p.lr > 0 and p.update_epochs >= 1 and p.total_steps >= 0, f"{name}.lr > 0, update_epochs >= 1, total_steps >= 0")
    t = c.task
    need(0 < t.dist_min <= t.dist_max, "task.dist_min must be in (0, dist_max]")
    need(0 < t.horizon_min <= t.horizon_max, "task.horizon_min must be in (0, horizon_max]")
    need(t.lateral_max >= 0 and t.success_radius > 0, "task.lateral_max >= 0 and task.success_radius > 0")
    need(0 < t.feasible_speed[0] < t.feasible_speed[1], "task.feasible_speed must be (low, high) with 0 < low < high")
    lo = max(t.horizon_min, t.dist_min / t.feasible_speed[1])
    hi = min(t.horizon_max, math.hypot(t.dist_max, t.lateral_max) / t.feasible_speed[0])
    need(lo <= hi, "task: no horizon satisfies both the horizon range and feasible_speed")
    t.alpha_beta  # noqa: B018 - validates swim_mode
    need(t.distribution in ("ahead", "tank"), f"task.distribution must be 'ahead' or 'tank', got '{t.distribution}'")
    need(t.d_ref_min > 0, "task.d_ref_min must be > 0")
    need(t.gait_change_penalty >= 0, "task.gait_change_penalty must be >= 0")
    from pdfs_plant.mjcf import INTEGRATORS

    need(t.integrator in ("",) + tuple(INTEGRATORS),
         f"task.integrator must be '' (the plant's own) or one of {', '.join(INTEGRATORS)}, got '{t.integrator}'")
    _check_tank(t.tank, need)
    need(t.u_min > 0 and t.ceff_max > 0 and t.max_cycles >= 1, "task.u_min, ceff_max > 0 and max_cycles >= 1")
    need(c.refine.rounds >= 0 and c.refine.k_surrogate_iters >= 0 and c.refine.plant_steps >= 0,
         "refine.rounds, k_surrogate_iters and plant_steps must be >= 0")
    need(1 <= c.refine.plant_shards <= c.ppo_refine.num_envs,
         f"refine.plant_shards must be in [1, ppo_refine.num_envs = {c.ppo_refine.num_envs}]")
    need(c.torch_threads >= 1, "torch_threads must be >= 1")
    need(c.eval.tasks in ("train", "tank"), f"eval.tasks must be 'train' or 'tank', got '{c.eval.tasks}'")
    need(c.eval.episodes >= 1 and c.eval.episodes_per_class >= 1, "eval.episodes and eval.episodes_per_class must be >= 1")
    need(c.select.rule in ("validation", "plant"), f"select.rule must be 'validation' or 'plant', got '{c.select.rule}'")
    need(c.select.episodes >= 1 and c.select.episodes_per_class >= 1,
         "select.episodes and select.episodes_per_class must be >= 1")
    from pdfs_plant.flow import FlowSpec, FlowSpecError

    need(1 <= len(c.refine.flows) <= c.ppo_refine.num_envs,
         f"refine.flows must hold 1 to ppo_refine.num_envs = {c.ppo_refine.num_envs} specs, "
         f"got {len(c.refine.flows)}")
    need(1 <= len(c.surrogate_flow.flows) <= c.ppo.num_envs,
         f"surrogate_flow.flows must hold 1 to ppo.num_envs = {c.ppo.num_envs} specs, got {len(c.surrogate_flow.flows)}")
    need(c.surrogate_flow.lag_s > 0, f"surrogate_flow.lag_s must be > 0 s, got {c.surrogate_flow.lag_s!r}")
    for where, specs in (("refine.flows", c.refine.flows), ("dataset.flow_specs", c.dataset.flow_specs),
                         ("surrogate_flow.flows", c.surrogate_flow.flows),
                         ("eval.flows", c.eval.flows), ("select.flows", c.select.flows),
                         ("task.flow", (c.task.flow,))):
        for spec in specs:
            try:
                FlowSpec.parse(spec)
            except FlowSpecError as exc:
                raise ConfigError(f"{where}: {exc}") from None
    from pdfs_plant.overrides import OverridesError

    try:
        c.task.plant_params()
    except OverridesError as exc:
        raise ConfigError(f"task.plant_file: {exc}") from None


def _check_tank(k: TankConfig, need) -> None:
    need(len(k.size) == 2 and min(k.size) > 2 * k.margin and k.margin >= 0,
         f"task.tank.size must be (length, width) m, each > 2 * margin = {2 * k.margin:g}")
    inner = max(k.size) - 2 * k.margin
    need(0 <= k.near_min <= k.dist_near <= k.dist_max,
         "task.tank: need 0 <= near_min <= dist_near <= dist_max")
    need(k.dist_max <= inner, f"task.tank.dist_max {k.dist_max:g} m does not fit the tank: at most "
         f"{inner:g} m (the longer side less two margins); make the tank larger or dist_max smaller")
    need(0 < k.horizon_min <= k.horizon_max, "task.tank.horizon_min must be in (0, horizon_max]")
    unknown = sorted(set(k.class_weights) - set(TASK_CLASSES))
    need(not unknown, f"task.tank.class_weights: unknown class(es) {', '.join(unknown)}; "
         f"known: {', '.join(TASK_CLASSES)}")
    w = [k.class_weights.get(c, 0.0) for c in TASK_CLASSES]
    need(all(x >= 0 for x in w) and sum(w) > 0, "task.tank.class_weights must be >= 0 with a positive sum")
    need(k.turn_rate > 0 and k.wall_penalty >= 0, "task.tank.turn_rate must be > 0, wall_penalty >= 0")
    need(0.0 <= k.ahead_tasks_share <= 1.0,
         f"task.tank.ahead_tasks_share must be in [0, 1] (a share of the draws), got {k.ahead_tasks_share!r}")


# ---- presets ---------------------------------------------------------------------------

REFINE_FLOWS = ("", "", "", "lateral=0.12:0.07", "lateral=0.28:0.04", "inflow=0.03,gust=0.2",
                "inflow=0.07,gust=0.3:0.7", "inflow=0.04,lateral=0.17:0.05")
"""The full preset's refinement flows, two of its 16 plant fish each: still water for 6, the
others the paper's perturbation kinds at sizes around (not at) the evaluation's (lateral 0.2 Hz
at 0.05 m/s, inflow 0.05 m/s with +-20 % gusts), so the evaluation stays out of sample. Jets
are left out: a jet's window is in plant time since the batch started, and the fish's later
trials start after it (evaluation trials all start at 0)."""


def full_config() -> TrainConfig:
    """The paper-scale run (`pdfs train all --config full --workers 2`: 547 s on a quiet 2-core
    machine, docs/results.md 6). What produced the shipped policy (then about an hour), except the
    surrogate's schedule: since issue 15 mini-batches of 256 at lr 2e-3 (the paper's 1e-3 at 64,
    scaled by the square root of the batch ratio) annealed to 0 by a cosine over at most 60
    epochs, patience 15, instead of constant 1e-3 at 64 for up to 300 epochs with patience 30
    (119-252 epochs per network): about 9 times fewer optimiser steps and 2.8 times fewer rows
    seen by the experts; on the same dataset test R^2 per mode within 0.001 of the old fit's,
    MAE within 0.006, Drift(K) lower at every K (docs/results.md section 1). Also since issue
    15: the plant steps with MuJoCo's `euler` integrator (task.integrator; the calibration
    within one unit of its last digit, docs/plant.md) and the refinement's 16 fish are two
    shards (refine.plant_shards = 2), one per worker; `full_implicitfast` is the preset as it
    was before (the shipped policy's plant and refinement streams)."""
    return TrainConfig(
        name="full",
        dataset=DatasetConfig(n_episodes=960, cycles_per_episode=48, n_fish=32, flow_fraction=0.25),
        surrogate=SurrogateConfig(batch_size=256, lr=2e-3, lr_schedule="cosine", max_epochs=60, patience=15),
        ppo=PPOConfig.surrogate(total_steps=3_000_000),
        ppo_refine=PPOConfig.cfd(num_envs=16, num_steps=32),
        refine=RefineConfig(rounds=8, k_surrogate_iters=2, plant_steps=4096, flows=REFINE_FLOWS, plant_shards=2),
        task=TaskConfig(integrator="euler"),
        eval=EvalConfig(episodes=64),
    ).validate()


def full_implicitfast_config() -> TrainConfig:
    """`full` as it was before issue 15 changed its plant and its refinement's layout: MuJoCo's
    implicitfast integrator (fish.xml's: the emulator's and `pdfs trial`'s plant) and the
    refinement's 16 fish as one environment. The shipped policy (models/) and the figures of
    docs/results.md measured before 2026-12-25 are of this preset; the config files that
    reproduce them name it as their base."""
    c = full_config()
    return dataclasses.replace(c, name="full_implicitfast",
                               task=dataclasses.replace(c.task, integrator="implicitfast"),
                               refine=dataclasses.replace(c.refine, plant_shards=1)).validate()


def quick_config() -> TrainConfig:
    """The whole chain in a few minutes on 2 cores (tests, smoke runs)."""
    return TrainConfig(
        name="quick",
        dataset=DatasetConfig(n_episodes=60, cycles_per_episode=24, n_fish=20),
        surrogate=SurrogateConfig(max_epochs=12, patience=5, drift_k=(1, 5, 10)),
        ppo=PPOConfig.surrogate(total_steps=600_000),
        ppo_refine=PPOConfig.cfd(num_envs=8, num_steps=32),
        refine=RefineConfig(rounds=2, k_surrogate_iters=1, plant_steps=256),
        eval=EvalConfig(episodes=16, flows=("", "lateral=0.2")),
        select=SelectConfig(episodes=8, episodes_per_class=2),
    ).validate()


PRESETS = {"quick": quick_config, "full": full_config, "full_implicitfast": full_implicitfast_config}


def load_config(name_or_file: str | Path) -> TrainConfig:
    """A preset name (`PRESETS`) or a JSON/TOML file (see the module docstring)."""
    key = str(name_or_file)
    if key in PRESETS:
        return PRESETS[key]()
    path = Path(key)
    if not path.exists():
        raise ConfigError(f"config '{key}' is neither a preset ({', '.join(PRESETS)}) nor an existing file")
    text = path.read_text()
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        elif path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            raise ConfigError(f"config file {path} must end in .json or .toml")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"config file {path} does not parse: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping at the top level")
    base_name = data.get("base", "full")
    if base_name not in PRESETS:
        raise ConfigError(f"config file {path}: base '{base_name}' is not one of {', '.join(PRESETS)}")
    merged = _merge(PRESETS[base_name]().to_dict(), {k: v for k, v in data.items() if k != "base"})
    return TrainConfig.from_dict(merged).validate()
