"""Markdown tables from a run's report.json (what docs/results.md quotes); a multi-seed run
(`pdfs train all --seeds`) starts with its per-seed table.

    python -m pdfs_train.report_md runs/full [--plant-only runs/full_plant_only]
    python -m pdfs_train.report_md --evaluation EVAL.json   # `python -m pdfs_train.evaluate --json`'s document
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _f(x, nd=3):
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def surrogate_tables(rep: dict) -> str:
    s = rep["stages"]["surrogate"]["summary"]
    out = ["| model | R^2 train const / up / down | R^2 test const / up / down | R^2 test all | MAE test (sd units) |",
           "|---|---|---|---|---|"]
    for kind, v in s.items():
        tr, te = v["r2_train"], v["r2_test"]
        out.append(f"| {kind} | {_f(tr['const'])} / {_f(tr['up'])} / {_f(tr['down'])} | "
                   f"{_f(te['const'])} / {_f(te['up'])} / {_f(te['down'])} | {_f(te['all'])} | {_f(v['mae_test']['all'])} |")
    out += ["", "| model | " + " | ".join(f"Drift({k}) pos m / yaw deg" for k in next(iter(s.values()))["drift_test"]) + " |",
            "|---|" + "---|" * len(next(iter(s.values()))["drift_test"])]
    for kind, v in s.items():
        out.append(f"| {kind} | " + " | ".join(f"{_f(d['pos_m'])} / {_f(d['yaw_deg'], 2)}" for d in v["drift_test"].values()) + " |")
    return "\n".join(out)


def eval_table(rep: dict) -> str:
    if rep["stages"]["evaluate"].get("tasks") == "tank":
        return tank_tables(rep["stages"]["evaluate"])
    ev = rep["stages"]["evaluate"]["conditions"]
    out = ["| condition | controller | e_pos mean m | e_pos median m | success | COT mean |", "|---|---|---|---|---|---|"]
    for cond, ctrls in ev.items():
        for name, m in ctrls.items():
            out.append(f"| {cond} | {name} | {_f(m['e_pos_mean'])} | {_f(m['e_pos_median'])} | "
                       f"{_f(m['success_rate'], 2)} ({m['n']}) | {_f(m['cot_mean'], 2)} |")
    return "\n".join(out)


def tank_tables(ev: dict) -> str:
    """A whole-tank evaluation (`eval.tasks = "tank"`): one table per task class (conditions x
    controllers), then the deployment figures per condition and controller."""
    conds = dict(sorted(ev["conditions"].items(), key=lambda kv: kv[0] != "still"))   # still water first
    classes = ev.get("tank", {}).get("classes") or list(next(iter(next(iter(conds.values())).values()))["by_class"])
    out = []
    for cls in classes:
        out += [f"**{cls}** ({ev.get('episodes_per_class')} tasks per condition)", "",
                "| condition | controller | success (se) | e_pos mean m | e_pos median m | COT mean | abnormal | COT change vs still |",
                "|---|---|---|---|---|---|---|---|"]
        for cond, ctrls in conds.items():
            for name, m in ctrls.items():
                c = m["by_class"].get(cls)
                if c is None:
                    continue
                out.append(f"| {cond} | {name} | {_f(c['success_rate'], 2)} ({_f(c.get('success_se'), 2)}) | "
                           f"{_f(c['e_pos_mean'])} | {_f(c['e_pos_median'])} | {_f(c['cot_mean'], 2)} | "
                           f"{_f(c.get('abnormal_rate'), 2)} | {_pct(c.get('cot_change_vs_still'))} |")
        out.append("")
    out += ["**deployment figures** (all classes together)", "",
            "| condition | controller | success | abnormal (count / n) | left tank | chatter | stall | non-finite | "
            "gust recovery median s (affected only) | within 0.4 s | not recovered | COT change vs still |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for cond, ctrls in conds.items():
        for name, m in ctrls.items():
            ge = m.get("gust_events")
            gust = (f"{_f(m.get('gust_recovery_s_median'), 2)} ({_f(m.get('gust_recovery_s_median_affected'), 2)}), "
                    f"{ge} events" if ge else "")
            within = _f(m.get("gust_within_0_4_s_rate"), 2) if ge else ""
            notrec = _f(1 - m["gust_recovered_rate"], 2) if ge else ""
            out.append(f"| {cond} | {name} | {_f(m['success_rate'], 2)} | {m.get('abnormal_count')} / {m['n']} | "
                       f"{_f(m.get('left_tank_rate'), 2)} | {_f(m.get('chatter_rate'), 2)} | {_f(m.get('stall_rate'), 2)} | "
                       f"{_f(m.get('nonfinite_rate'), 2)} | {gust} | {within} | {notrec} | {_pct(m.get('cot_change_vs_still'))} |")
    return "\n".join(out)


def _pct(x):
    return "" if x is None else f"{100 * x:+.1f} %"


def transfer_table(rep: dict) -> str:
    r = rep["stages"]["refine"]
    out = []
    t = r.get("transfer") or {}
    out.append(f"R_sur (stage 1, last updates) = {_f(t.get('R_sur'))}; R_plant first update = {_f(t.get('R_plant_first'))}; "
               f"drop = {_f(t.get('drop'))}; R_plant last round = {_f(t.get('R_plant_last'))}")
    out += ["", "| round | plant steps | plant return | plant e_pos m | plant success | surrogate return |", "|---|---|---|---|---|---|"]
    for x in r["rounds"]:
        out.append(f"| {x['round']} | {x['plant_env_steps']} | {_f(x['plant_return'])} | {_f(x['plant_e_pos'])} | "
                   f"{_f(x['plant_success'], 2)} | {_f(x['surrogate_return'])} |")
    return "\n".join(out)


def seeds_table(rep: dict) -> str:
    """A multi-seed run (`pdfs train all --seeds`): one row per seed, the chosen one marked."""
    ch = rep.get("chosen", {})
    out = [f"chosen: seed {ch.get('seed')} (by the {ch.get('rule', 'refinement on the plant')}; never by the evaluation)", "",
           "| seed | stage 1 return | stage 1 success | plant return (last round) | plant success (last round) | "
           "plant e_pos m | drop | stage 1 s | refine s | validation success | validation median e_pos m | policy sha256 |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for seed, s in sorted(rep["seeds"].items(), key=lambda kv: int(kv[0])):
        mark = " (chosen)" if int(seed) == ch.get("seed") else ""
        out.append(f"| {seed}{mark} | {_f(s['pretrain_return'])} | {_f(s['pretrain_success'], 2)} | {_f(s['plant_return'])} | "
                   f"{_f(s['plant_success'], 2)} | {_f(s['plant_e_pos'])} | {_f(s['drop'])} | {_f(s['pretrain_s'], 1)} | "
                   f"{_f(s['refine_s'], 1)} | {_f(s.get('validation_success'), 3)} | {_f(s.get('validation_e_pos_median'))} | "
                   f"{(s.get('policy_sha256') or 'n/a')[:12]} |")
    return "\n".join(out)


def _merge_evaluations(docs: list[dict]) -> dict:
    """Several evaluation documents of the same tasks (e.g. the policies and the baselines run
    apart) as one: their conditions' controllers side by side."""
    out = dict(docs[0])
    out["conditions"] = {}
    for d in docs:
        if (d.get("seed"), d.get("episodes"), d.get("tasks")) != (out.get("seed"), out.get("episodes"), out.get("tasks")):
            raise SystemExit("report_md: the evaluation documents are not of the same tasks (seed, episodes, tasks differ)")
        for cond, ctrls in d["conditions"].items():
            out["conditions"].setdefault(cond, {}).update(ctrls)
    if out.get("tasks") == "tank":
        from pdfs_train.evaluate import cot_changes

        cot_changes(out)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path, nargs="?")
    ap.add_argument("--plant-only", type=Path, default=None)
    ap.add_argument("--evaluation", type=Path, action="append", default=[],
                    help="an evaluation document (python -m pdfs_train.evaluate --json); repeatable, merged by condition")
    a = ap.parse_args(argv)
    if a.evaluation:
        ev = _merge_evaluations([json.loads(p.read_text()) for p in a.evaluation])
        print(tank_tables(ev) if ev.get("tasks") == "tank" else eval_table({"stages": {"evaluate": ev}}))
        return 0
    if a.run is None:
        ap.error("give a run directory or --evaluation FILE")
    rep = json.loads((a.run / "report.json").read_text())
    st = rep["stages"]
    if "seeds" in rep:
        print(f"## seeds\n\n{seeds_table(rep)}\n")
    for name, fn in (("surrogate", surrogate_tables), ("refine", transfer_table), ("evaluate", eval_table)):
        if name in st:
            print(f"## {name}\n\n{fn(rep)}\n")
    print("## stages\n\n| stage | wall s | env steps |\n|---|---|---|")
    for s, v in st.items():
        steps = v.get("env_steps", v.get("plant_env_steps", ""))
        print(f"| {s} | {_f(v.get('wall_s'), 1)} | {steps} |")
    if "pdfs_time_to_criterion" in rep:
        print(f"\nPD-FS to criterion: {json.dumps(rep['pdfs_time_to_criterion'])}")
    if a.plant_only:
        po = json.loads((a.plant_only / "report.json").read_text())["stages"]["plant_only"]
        keys = ("criterion_success", "reached", "env_steps", "seconds", "wall_s_to_criterion", "env_steps_to_criterion")
        print("\nplant only: " + json.dumps({k: po.get(k) for k in keys}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
