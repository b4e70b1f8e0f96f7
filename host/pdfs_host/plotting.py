"""Plots of a trial log (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import math
from pathlib import Path

from pdfs_host.errors import PdfsError
from pdfs_host.metrics import find_window
from pdfs_host.trial_log import TrialLog


def _speed(fixes: list[dict], tel_t0: float | None) -> tuple[list[float], list[float]]:
    """Speed from consecutive fixes (tracker time), smoothed over ~0.3 s windows."""
    ts, vs = [], []
    j = 0
    for i in range(1, len(fixes)):
        while fixes[i]["fix_t"] - fixes[j]["fix_t"] > 0.3 and j < i - 1:
            j += 1
        dt = fixes[i]["fix_t"] - fixes[j]["fix_t"]
        if dt <= 0:
            continue
        d = math.hypot(fixes[i]["x_m"] - fixes[j]["x_m"], fixes[i]["y_m"] - fixes[j]["y_m"])
        ts.append(fixes[i]["fix_t"] - fixes[0]["fix_t"])
        vs.append(d / dt)
    return ts, vs


def plot_log(log: TrialLog, output: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(output)
    if out.suffix.lower() != ".png":
        raise PdfsError(f"plot output {out} is not a .png file", hint="e.g. -o trial.png")
    if not out.parent.exists():
        raise PdfsError(f"the folder of {out} does not exist", hint=f"create {out.parent} first")
    rows = log.rows
    try:
        start, end, _ = find_window(rows)
    except PdfsError:
        start, end = 0, len(rows) - 1
    tel = [r for r in rows if r["kind"] == "tel" and "board_t" in r]
    if not tel:
        raise PdfsError(f"{log.path} holds no telemetry to plot", hint="was the trial started?")
    t0 = rows[start].get("board_t", tel[0]["board_t"])
    t = [r["board_t"] - t0 for r in tel]
    fixes = [r for r in rows if r["kind"] == "fix"]
    cycles = [r for r in rows if r["kind"] == "cycle" and "board_t" in r]

    fig, axes = plt.subplots(3, 2, figsize=(13, 11))
    ax = axes[0, 0]
    if fixes:
        ax.plot([f["x_m"] for f in fixes], [f["y_m"] for f in fixes], "-", lw=1, label="tracked path")
        win = [f for f in rows[start:end + 1] if f["kind"] == "fix"]
        if win:
            ax.plot(win[0]["x_m"], win[0]["y_m"], "go", label="start")
            ax.plot(win[-1]["x_m"], win[-1]["y_m"], "bs", label="end")
    tgt = log.meta.get("target_tank")
    if tgt:
        ax.plot(tgt[0], tgt[1], "r*", ms=14, label="target")
    ax.set_title("trajectory (tank frame)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)

    ax = axes[0, 1]
    for j in range(3):
        ax.plot(t, [r.get(f"setpoint{j}_cdeg", 0) / 100 for r in tel], lw=0.8, label=f"joint {j}")
    ax.set_title("joint setpoints")
    ax.set_xlabel("board time since start [s]")
    ax.set_ylabel("deg")
    ax.legend(loc="best", fontsize=8)

    ax = axes[1, 0]
    ax.plot(t, [r.get("freq_mhz", 0) / 1000 for r in tel], label="freq [Hz]")
    ax.plot(t, [r.get("amp_cdeg", 0) / 1000 for r in tel], label="amp [deg/10]")
    ax.plot(t, [r.get("bias_cdeg", 0) / 1000 for r in tel], label="bias [deg/10]")
    ax.set_title("CPG gait (nu, r, b)")
    ax.set_xlabel("board time since start [s]")
    ax.legend(loc="best", fontsize=8)

    ax = axes[1, 1]
    if cycles:
        ct = [c["board_t"] - t0 for c in cycles]
        for j, name in enumerate(("freq", "amp", "steer")):
            ax.step(ct, [c.get(f"action{j}_x10000", 0) / 10000 for c in cycles], where="post", label=f"a{j} {name}")
    else:
        for j, name in enumerate(("freq", "amp", "steer")):
            ax.plot(t, [r.get(f"action{j}_x127", 0) / 127 for r in tel], label=f"a{j} {name}")
    ax.set_ylim(-1.1, 1.1)
    ax.set_title("policy actions (per cycle)")
    ax.set_xlabel("board time since start [s]")
    ax.legend(loc="best", fontsize=8)

    ax = axes[2, 0]
    ax.plot(t, [r.get("power_mw", 0) / 1000 for r in tel], lw=0.8)
    ax.set_title("electrical power")
    ax.set_xlabel("board time since start [s]")
    ax.set_ylabel("W")

    ax = axes[2, 1]
    st, sv = _speed(fixes, None)
    ax.plot(st, sv, lw=0.8)
    ax.set_title("speed from tracked fixes (0.3 s window)")
    ax.set_xlabel("tracker time since first fix [s]")
    ax.set_ylabel("m/s")

    build = log.meta.get("build_id", "?")
    ph = log.meta.get("policy_hash", "?")
    fig.suptitle(f"{log.path.name}: mode {log.meta.get('mode', '?')}, build {build}, policy {ph}"
                 + ("" if not log.truncated else " (log incomplete)"))
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=90)
    except OSError as exc:
        raise PdfsError(f"cannot write {out}: {exc.strerror}", hint="check the path and its permissions") from None
    finally:
        plt.close(fig)
    return out
