"""The host commands against the real emulator (`pdfs emulate` in its own process: the
firmware's C code, the plant, a pty). The emulator's own end-to-end suite is tests/e2e/;
these check the CLI's side: flash, trial (tracker found by itself), metrics."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from host_support import CliPdfs, telemetry_rows
from pdfs_host.trial_log import read_log

pdfs = CliPdfs()   # `pdfs ARGV` in this process (click CliRunner)

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def emulator(tmp_path_factory):
    d = tmp_path_factory.mktemp("emu")
    xdg = d / "xdg"
    xdg.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / d) for d in ("core", "plant", "host", "training")]),
               XDG_RUNTIME_DIR=str(xdg), OMP_NUM_THREADS="1")
    port_file = d / "emu.port"
    err = open(d / "emu.stderr", "w")
    proc = subprocess.Popen([sys.executable, "-m", "pdfs_host", "emulate", "--port-file", str(port_file),
                             "--flash", str(d / "flash.bin"), "--seed", "1", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=err, env=env)
    deadline = time.monotonic() + 120
    while not port_file.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f"pdfs emulate did not start: {(d / 'emu.stderr').read_text()[-2000:]}")
        time.sleep(0.1)
    yield {"port": port_file.read_text().strip(), "xdg": xdg, "dir": d}
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
    err.close()


@pytest.fixture
def emu(emulator, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(emulator["xdg"]))
    return emulator


def test_ports_lists_the_emulator(emu):
    assert pdfs(["ports"]) == 0
    assert emu["port"] in pdfs.readouterr().out


def test_flash_the_shipped_policy_verify_and_skip(emu):
    blob = ROOT / "models" / "policy.bin"
    assert pdfs(["flash", "--port", emu["port"], "--policy", str(blob), "--force"]) == 0
    out = pdfs.readouterr().out
    assert "verified" in out and blob.read_bytes()[24:32].hex() in out
    assert pdfs(["flash", "--port", emu["port"], "--policy", str(blob)]) == 0
    assert "already active" in pdfs.readouterr().out


def test_firmware_flash_refuses_the_emulator(emu):
    assert pdfs(["flash", "--port", emu["port"], "--firmware"]) == 1
    err = pdfs.readouterr().err
    assert "emulator" in err and "-sim" in err and err.count("\n") == 1


@pytest.mark.parametrize("mode", ["onboard", "host", "open-loop"])
def test_trial_then_metrics_agree(emu, tmp_path, mode):
    log = tmp_path / f"trial_{mode}.csv"
    argv = ["trial", "--port", emu["port"], "--log", str(log), "--target", "0.5,0.1", "--horizon", "4",
            "--mode", mode, "--json"]
    if mode == "open-loop":
        argv += ["--gait", "2.5,25"]
    rc = pdfs(argv)
    out, err = pdfs.readouterr()
    assert rc == 0, err
    s = json.loads(out)
    assert s["end_reason"] == "horizon" and s["complete"]
    assert s["duration_s"] == pytest.approx(4.0, abs=0.05)
    assert 95 <= s["rate_hz"] <= 101 and s["lost_frames"] == 0 and s["crc_errors"] == 0
    assert s["distance_m"] > 0.05 and s["e_pos_m"] is not None and s["cot"] is not None
    lg = read_log(log)
    assert lg.meta["build_id"].endswith("-sim") and lg.meta["emulator"] is True
    assert pdfs(["metrics", str(log), "--json"]) == 0
    again = json.loads(pdfs.readouterr().out)
    s.pop("log"), again.pop("log")
    assert again == s


def test_ctrl_c_stops_the_fish_on_the_emulator(emu, tmp_path):
    log = tmp_path / "int.mcap"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / d) for d in ("core", "plant", "host", "training")]))
    p = subprocess.Popen([sys.executable, "-m", "pdfs_host", "trial", "--port", emu["port"], "--log", str(log),
                          "--target", "1", "--horizon", "60", "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and telemetry_rows(log) < 300:
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    s = json.loads(out)
    assert s["end_reason"] == "stop_command" and s["complete"] and s["samples"] >= 200
    rows = read_log(log).rows
    notes = [r["note"] for r in rows if r["kind"] == "host"]
    assert "STOP acknowledged" in notes
