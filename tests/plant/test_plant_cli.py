"""`pdfs plant sweep`: the table and the JSON rows, and bad input."""

from __future__ import annotations

import json

import pytest

from pdfs_host import cli

KEYS = {"f_hz", "amp_deg", "speed_bl_s", "power_w", "cot", "strouhal", "speed_m_s", "tail_pp_m",
        "head_yaw_pp_deg", "joint_amp_deg", "settled"}


def test_sweep_json_rows(capsys):
    assert cli.main(["plant", "sweep", "--json", "--f", "2,4", "--amp", "20", "--duration", "2"]) == 0
    out = capsys.readouterr()
    rows = json.loads(out.out)
    assert [(r["f_hz"], r["amp_deg"]) for r in rows] == [(2.0, 20.0), (4.0, 20.0)]
    for r in rows:
        assert KEYS <= set(r)
        assert r["speed_bl_s"] == pytest.approx(r["speed_m_s"] / 0.25, rel=1e-2)
        assert r["power_w"] > 1.0 and 0.3 < r["cot"] < 10 and 0.1 < r["strouhal"] < 1.5
    assert rows[1]["speed_m_s"] > rows[0]["speed_m_s"]
    assert "gaits" in out.err  # progress on stderr, data on stdout


def test_sweep_table(capsys):
    assert cli.main(["plant", "sweep", "--f", "3", "--amp", "10", "--duration", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:4] == ["f", "Hz", "A", "deg"] and len(out) == 3


@pytest.mark.parametrize("args, words", [
    (["--f", "7"], "outside the action range"),
    (["--amp", "x"], "not a number"),
    (["--f", ""], "is empty"),
    (["--duration", "0.5"], "too short"),
    (["--flow", "gust=0.2"], "needs a mean inflow"),
])
def test_sweep_bad_input(capsys, args, words):
    assert cli.main(["plant", "sweep", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdfs: error: ") and words in err


def test_plant_without_subcommand(capsys):
    assert cli.main(["plant"]) == 2
    assert "needs a subcommand" in capsys.readouterr().err
