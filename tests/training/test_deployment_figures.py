"""The deployment figures' definitions (pdfs_train.deployment) on constructed episodes with
known answers, the baselines' whole-tank extensions, and a whole-tank evaluation end to end
(one task per class, still water)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdfs_train import deployment as dep
from pdfs_plant.flow import FlowSpec


def test_chatter_counts_reversed_jumps_of_the_gait_only():
    calm = np.zeros((11, 3))
    calm[1:, 2] = np.tile([1.0, -1.0], 5)           # steering bang-bang is not gait chatter
    assert dep.chatter_fraction(calm) == 0.0
    jumpy = np.zeros((11, 3))
    jumpy[1:, 0] = np.tile([0.8, -0.8], 5)          # 3.2 Hz up and down every cycle
    # 10 cycles, 9 changes, 8 reversals of a jump: 8 of 10 cycles
    assert dep.chatter_fraction(jumpy) == pytest.approx(0.8)
    one_step = np.zeros((11, 3))
    one_step[6:, 1] = 1.0                            # one amplitude step, never reversed
    assert dep.chatter_fraction(one_step) == 0.0


def test_stall_is_no_progress_for_the_window_outside_the_radius():
    t = np.arange(0, 20.5, 0.5)
    moving = 1.5 - 0.05 * t
    assert not dep.stalled(t, moving, 0.0, 0.1)
    stuck = np.where(t < 5, 1.5 - 0.1 * t, 1.0)
    assert dep.stalled(t, stuck, 0.0, 0.1)
    arrived = np.where(t < 5, 0.5 - 0.1 * t, 0.05)    # waiting inside the radius is not a stall
    assert not dep.stalled(t, arrived, 0.0, 0.1)


def _gust_episode(recover_after: float | None):
    """A fish cruising at 0.2 m/s under inflow 0.05 m/s whose gust at t = 4 s (knot 4, period 1)
    slows it to 0.1 m/s until `recover_after` s after the onset."""
    ts = np.arange(0.0, 10.0, 0.01)
    inflow = np.where(ts < 4, 0.05, np.where(ts < 5, 0.05 + 0.01 * (1 - np.cos(math.pi * (ts - 4))) / 2, 0.06))
    u = np.full_like(ts, 0.2)
    if recover_after is not None:
        u[(ts >= 4) & (ts < 4 + recover_after)] = 0.1
    else:
        u[ts >= 4] = 0.1
    td = np.arange(0.0, 10.01, 0.5)                  # decisions every 0.5 s
    return {"speed": np.stack([ts, u, -inflow], 1), "trace": {"t": td}, "horizon": 10.0}


def test_gust_recovery_is_the_time_back_inside_the_band():
    flow = FlowSpec.parse("inflow=0.05,gust=0.2")
    r = dep.gust_recoveries(_gust_episode(0.3), flow)
    assert len(r) == 1
    # the running one-cycle (0.5 s) mean is back within 10 % of 0.2 (0.02 m/s) once at most a
    # fifth of its window (0.1 s) is the slow part: 0.3 + 0.5 - 0.1 = 0.7 s after the onset
    assert r[0] == pytest.approx(0.7, abs=0.011)
    assert dep.gust_recoveries(_gust_episode(None), flow) == [None]
    assert dep.gust_recoveries(_gust_episode(0.0), flow) == [0.0]
    assert dep.gust_recoveries(_gust_episode(0.3), FlowSpec.parse("lateral=0.2")) == []


def test_flags_and_summary():
    rec = {"trace": {"t": np.arange(0, 12.5, 0.5), "dist": np.full(25, 1.0), "action": np.zeros((25, 3)),
                     "finite": np.ones(25, bool), "t0": 0.0}, "left_tank": False}
    f = dep.flags(rec, 0.1)
    assert f["stall"] and f["abnormal"] and not f["chatter"] and not f["left_tank"] and not f["nonfinite"]
    rec2 = {"trace": dict(rec["trace"], dist=np.linspace(1, 0, 25), finite=np.r_[np.ones(24, bool), False]),
            "left_tank": True}
    f2 = dep.flags(rec2, 0.1)
    assert f2["nonfinite"] and f2["left_tank"] and not f2["stall"]
    s = dep.summarize_flags([{"flags": f, "gust_recovery": [0.2, None]}, {"flags": f2, "gust_recovery": [0.0]},
                             {"flags": {**f, "stall": False, "abnormal": False}, "gust_recovery": []}])
    assert s["abnormal_count"] == 2 and s["abnormal_rate"] == pytest.approx(2 / 3)
    assert s["gust_events"] == 3 and s["gust_recovered_rate"] == pytest.approx(2 / 3)
    assert s["gust_within_0_4_s_rate"] == pytest.approx(2 / 3) and s["gust_unaffected_rate"] == pytest.approx(1 / 3)


def test_cot_change_pairs_the_same_tasks():
    still = [{"cot": 2.0}, {"cot": 2.0}, {"cot": None}]
    flow = [{"cot": 2.2}, {"cot": 2.6}, {"cot": 9.0}]
    ch, n = dep.cot_change(flow, still)
    assert n == 2 and ch == pytest.approx(0.2)


def _speed_map():
    from pdfs_train.baselines import SpeedMap

    return SpeedMap(np.array([0.2, 0.08, 0.04, 0.0, 0.0, 0.0]), 0.01, 100, turn_gain=-0.7)


def _obs(fwd, lat, t_left=10.0):
    o = np.zeros((len(fwd), 12))
    o[:, 0], o[:, 1], o[:, 5] = fwd, lat, t_left
    return o


def test_pid_turns_to_a_target_behind_and_keeps_its_side():
    from pdfs_train.baselines import PID, TURN_A0

    pid = PID(_speed_map(), tank=True)
    pid.reset(2)
    a = pid(_obs([-1.0, -1.0], [0.05, -0.05]), np.ones(2, bool))
    assert (a[:, 0] == TURN_A0).all()
    # turn_gain < 0: a positive yaw rate (left) needs a negative steering command
    assert a[0, 2] == -1.0 and a[1, 2] == 1.0
    # the target crosses to the other side while still behind: the turn keeps its side
    b = pid(_obs([-1.0, -1.0], [-0.05, 0.05]), np.zeros(2, bool))
    np.testing.assert_array_equal(b[:, 2], a[:, 2])
    # once the target is ahead it steers proportionally again
    c = pid(_obs([1.0, 1.0], [0.1, -0.1]), np.zeros(2, bool))
    assert abs(c[0, 2]) < 1 and c[0, 0] != TURN_A0


def test_fixed_gait_steers_on_the_arc_through_the_target():
    from pdfs_train.baselines import FixedGait

    fg = FixedGait(_speed_map(), tank=True)
    fg.reset(3)
    a = fg(_obs([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], t_left=10.0), np.ones(3, bool))
    assert a[0, 2] == 0.0                                   # straight ahead: no steering
    # 90 deg left at 1 m: a half circle of radius 0.5 (length pi/2), yaw rate (pi/20) * 2
    assert a[1, 2] == pytest.approx(np.clip(math.pi / 20 * 2 / -0.7, -1, 1))
    assert a[2, 2] == 0.0                                   # station: nothing to swim for
    legacy = FixedGait(_speed_map())
    legacy.reset(1)
    assert legacy(_obs([1.0], [1.0]), np.ones(1, bool))[0, 2] == 0.0


def test_the_whole_tank_evaluation_reports_every_class(tmp_path):
    import dataclasses

    from pdfs_train.config import TASK_CLASSES, quick_config
    from pdfs_train.evaluate import CheckpointController, evaluate_all, tank_eval_tasks
    from pathlib import Path

    ckpt = Path(__file__).resolve().parents[2] / "models" / "checkpoints" / "pdfs_full_seed0.pt"
    cfg = quick_config()
    short = dataclasses.replace(cfg.task.tank, horizon_min=5.0, horizon_max=6.0, dist_max=1.0)   # CI-sized trials
    cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, tank=short),
                              eval=dataclasses.replace(cfg.eval, tasks="tank", episodes_per_class=1, flows=("",),
                                                       controllers=("policy",)))
    _, tasks = tank_eval_tasks(cfg)
    assert np.all(np.diff(tasks["horizon"]) >= 0) and sorted(tasks["task_class"].tolist()) == list(range(5))
    res = evaluate_all(None, cfg, log=lambda s: None, controllers=[CheckpointController(ckpt)])
    s = res["conditions"]["still"]["policy"]
    assert res["tasks"] == "tank" and res["episodes"] == len(TASK_CLASSES)
    assert set(s["by_class"]) == set(TASK_CLASSES) and all(c["n"] == 1 for c in s["by_class"].values())
    for key in ("abnormal_rate", "left_tank_rate", "chatter_rate", "stall_rate", "nonfinite_rate"):
        assert 0.0 <= s[key] <= 1.0
    from pdfs_train.report_md import tank_tables

    md = tank_tables(res)
    for name in TASK_CLASSES:
        assert f"**{name}**" in md
    assert md.count("| still | policy |") == len(TASK_CLASSES) + 1     # a row per class and the figures' row


def test_evaluate_cli_refuses_a_controller_it_does_not_run(capsys):
    from pathlib import Path

    from pdfs_train.evaluate import main

    blob = Path(__file__).resolve().parents[2] / "models" / "policy.bin"
    assert main(["--config", "quick", "--blob", f"policy_int8={blob}", "--controllers", "pid", "--tasks", "tank"]) != 0
    err = capsys.readouterr().err
    assert "pid" in err and "policy_int8" in err and len(err.strip().splitlines()) <= 2


def test_cot_change_of_runs_made_apart_is_the_same_as_together():
    from pdfs_train.evaluate import cot_changes
    from pdfs_train.report_md import _merge_evaluations

    def doc(cond, cots):
        recs = [{"task_class": i % 5, "cot": c} for i, c in enumerate(cots)]
        by_class = {n: {} for n in ("ahead", "beside", "behind", "near_slow", "station")}
        return {"seed": 10000, "episodes": len(cots), "tasks": "tank",
                "conditions": {cond: {"policy": {"records": recs, "by_class": by_class}}}}

    merged = _merge_evaluations([doc("still", [2.0] * 10), doc("lateral=0.2", [2.2] * 5 + [None] * 5)])
    m = merged["conditions"]["lateral=0.2"]["policy"]
    assert m["cot_change_vs_still"] == pytest.approx(0.1) and m["cot_pairs"] == 5
    assert m["by_class"]["ahead"]["cot_change_vs_still"] == pytest.approx(0.1)
    assert "cot_change_vs_still" not in merged["conditions"]["still"]["policy"]
    cot_changes({"conditions": {"jet=3:1.5": {}}})           # no still water: nothing to do
    with pytest.raises(SystemExit, match="not of the same tasks"):
        _merge_evaluations([doc("still", [2.0] * 10), doc("lateral=0.2", [2.0] * 5)])
