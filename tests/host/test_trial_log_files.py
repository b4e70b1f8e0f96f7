"""Trial logs: round trips by extension, and crash safety (a writer killed mid-stream leaves
a file that reads back up to that point)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pdfs_host.errors import PdfsError
from pdfs_host.trial_log import open_writer, read_log, sidecar_path

ROOT = Path(__file__).resolve().parents[2]


def tel_row(i):
    return {"kind": "tel", "host_t": i * 0.01, "seq": i & 0xFF, "t_us": i * 10000, "board_t": i * 0.01,
            "tel_seq": i, "power_mw": 1000 + i, "accel_x": -3, "flags": 1, "tel_dropped": 0, "state": 1}


@pytest.mark.parametrize("ext", ["csv", "mcap"])
def test_round_trip(tmp_path, ext):
    path = tmp_path / f"t.{ext}"
    meta = {"build_id": "abc-sim", "policy_hash": "0011223344556677", "spec_id": "obs_v1",
            "args": {"target": [1.0, 0.0]}}
    rows = [tel_row(i) for i in range(50)]
    rows.insert(10, {"kind": "fix", "host_t": 0.1, "fix_t": 12.5, "x_m": 0.1 + 1e-12, "y_m": -2.0, "yaw_rad": 3.0})
    rows.insert(20, {"kind": "host", "host_t": 0.2, "note": "START_TRIAL, with a comma \"and quotes\""})
    with open_writer(path, meta) as w:
        for r in rows:
            w.write(r)
        w.update_meta({"target_tank": [1.5, 2.5]})
    log = read_log(path)
    assert not log.truncated
    assert log.rows == rows            # floats survive exactly
    assert log.meta["build_id"] == "abc-sim" and log.meta["policy_hash"] == "0011223344556677"
    assert log.meta["target_tank"] == [1.5, 2.5] and log.meta["complete"] is True
    if ext == "csv":
        assert json.loads(sidecar_path(path).read_text())["args"] == {"target": [1.0, 0.0]}


def test_mcap_has_metadata_inside_and_opens_with_the_mcap_reader(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "t.mcap"
    with open_writer(path, {"build_id": "abc", "policy_hash": "ff" * 8}) as w:
        for i in range(20):
            w.write(tel_row(i))
    with open(path, "rb") as f:
        reader = make_reader(f)
        metas = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metas["pdfs.trial"]["policy_hash"] == "ff" * 8
        assert sum(1 for _ in reader.iter_messages(topics=["/pdfs/tel"])) == 20


def test_bad_extension_and_missing_folder(tmp_path):
    with pytest.raises(PdfsError, match="extension"):
        open_writer(tmp_path / "t.parquet", {})
    with pytest.raises(PdfsError, match="does not exist"):
        open_writer(tmp_path / "nope" / "t.csv", {})


def test_torn_csv_line_is_dropped(tmp_path):
    path = tmp_path / "t.csv"
    with open_writer(path, {}) as w:
        for i in range(5):
            w.write(tel_row(i))
    with open(path, "a") as f:
        f.write("0.5,tel,3,12")   # a row cut mid-write
    log = read_log(path)
    assert len(log.rows) == 5


WRITER = r"""
import sys, time
from pdfs_host.trial_log import open_writer
w = open_writer(sys.argv[1], {"build_id": "killed"})
i = 0
while True:
    w.write({"kind": "tel", "host_t": i * 0.001, "seq": i & 255, "t_us": i, "board_t": i / 1e6, "tel_seq": i,
             "power_mw": i % 60000})
    if i == 200:
        print("ready", flush=True)
    i += 1
    time.sleep(0.0005)
"""


@pytest.mark.parametrize("ext", ["csv", "mcap"])
def test_killed_writer_leaves_a_readable_log(tmp_path, ext):
    path = tmp_path / f"k.{ext}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "core"), str(ROOT / "host")]))
    p = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, env=env)
    try:
        assert p.stdout.readline().strip() == b"ready"
        time.sleep(0.2)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    log = read_log(path)
    assert log.truncated
    assert log.meta["build_id"] == "killed"
    n = len(log.rows)
    assert n > 200
    # every row up to the kill is there, in order, intact
    assert [r["tel_seq"] for r in log.rows] == list(range(n))
    assert all(r["power_mw"] == r["tel_seq"] % 60000 for r in log.rows)
