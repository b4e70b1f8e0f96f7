"""Smoke tests of the `pdfs` entry point: version, doctor, error rendering, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path

import pytest

import pdfs_host
from pdfs_host import cli
from pdfs_host.errors import PdfsError

REPO_ROOT = Path(__file__).resolve().parents[1]


def venv_bin(name: str) -> Path | None:
    candidate = Path(sys.executable).parent / name
    return candidate if candidate.is_file() else None


def run_pdfs(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Runs the installed console script when there is one, else `python -m pdfs_host`."""
    script = venv_bin("pdfs")
    cmd = [str(script)] if script else [sys.executable, "-m", "pdfs_host"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, timeout=timeout, cwd=REPO_ROOT)


def test_version_subprocess():
    out = run_pdfs("--version")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"pdfs {pdfs_host.__version__}"


def test_module_entry_point_matches_script():
    out = subprocess.run([sys.executable, "-m", "pdfs_host", "--version"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"pdfs {pdfs_host.__version__}"


def test_version_in_process(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"pdfs {pdfs_host.__version__}"


def test_doctor_lists_every_check_and_exit_matches_verdict():
    out = run_pdfs("doctor")
    for name in ("python", "numpy", "onnxruntime", "mujoco", "torch", "arm-none-eabi-gcc", "tool-scons",
                 "platformio core dir"):
        assert name in out.stdout, f"doctor does not report {name}:\n{out.stdout}"
    complete = "deploy set: complete" in out.stdout
    assert (out.returncode == 0) == complete, out.stdout + out.stderr
    if not complete:
        assert out.stderr.strip().startswith("pdfs: error: deploy set incomplete: missing ")


def test_doctor_deploy_set_complete_after_setup():
    """scripts/setup.sh promises the deploy set; this is the machine it ran on."""
    out = run_pdfs("doctor")
    assert out.returncode == 0, f"run `bash scripts/setup.sh`:\n{out.stdout}\n{out.stderr}"


def test_doctor_json_in_process(capsys):
    status = cli.main(["doctor", "--json"])
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["version"] == pdfs_host.__version__
    names = {c["name"] for c in report["checks"]}
    assert {"python", "numpy", "onnxruntime", "mujoco", "torch", "tool-scons"} <= names
    assert status == (0 if report["deploy_complete"] else 1)
    missing = [c["name"] for c in report["checks"] if c["required"] and not c["ok"]]
    assert bool(missing) != report["deploy_complete"]


def test_doctor_reports_the_cpu_int8_features_and_exactness(capsys):
    """The CPU's int8 features (what onnxruntime's int8 kernel is here) and onnxruntime vs
    the int8 reference on the shipped model: exact on this CPU, whichever it is."""
    cli.main(["doctor", "--json"])
    report = json.loads(capsys.readouterr().out)
    feats = report["cpu_int8"]
    for key in ("avx2", "avx512bw", "avx512_vnni", "avx_vnni", "amx_int8", "asimddp", "int16_pairs", "mlas_int8_kernel"):
        assert key in feats
    checks = {c["name"]: c for c in report["checks"]}
    assert checks["cpu int8"]["detail"].count(" yes") + checks["cpu int8"]["detail"].count(" no") >= 5
    exact = checks["int8 exactness"]
    assert exact["ok"] and " 0 of 5000 inputs differ" in exact["detail"], (exact, feats)


def test_unknown_command_subprocess():
    out = run_pdfs("frobnicate")
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("pdfs: error: unknown command 'frobnicate' (commands: ")
    assert "doctor" in lines[0]


def test_bad_option_is_one_line_usage_error(capsys):
    assert cli.main(["doctor", "--no-such-option"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdfs: error: unrecognized arguments: --no-such-option")


def test_no_command_prints_help_and_fails(capsys):
    assert cli.main([]) == 2
    assert "COMMAND" in capsys.readouterr().err


def _fake_command(func):
    def register(subparsers):
        parser = subparsers.add_parser("fake", help="test double")
        parser.set_defaults(func=func)

    return types.SimpleNamespace(register=register)


def test_pdfs_error_rendered_once_with_hint_and_exit_code(monkeypatch, capsys):
    def boom(args):
        raise PdfsError("port /dev/ttyX does not exist", hint="pass --port", exit_code=3)

    monkeypatch.setattr(cli, "discover_commands", lambda: [_fake_command(boom)])
    assert cli.main(["fake"]) == 3
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == "pdfs: error: port /dev/ttyX does not exist (pass --port)\n"


def test_keyboard_interrupt_exits_130(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "discover_commands", lambda: [_fake_command(interrupted)])
    assert cli.main(["fake"]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_command_status_is_exit_code(monkeypatch):
    monkeypatch.setattr(cli, "discover_commands", lambda: [_fake_command(lambda args: 4)])
    assert cli.main(["fake"]) == 4
    monkeypatch.setattr(cli, "discover_commands", lambda: [_fake_command(lambda args: None)])
    assert cli.main(["fake"]) == 0


def test_broken_command_module_does_not_break_the_cli(monkeypatch, capsys):
    broken = cli._UnavailableCommand("train", ModuleNotFoundError("No module named 'torch'", name="torch"))
    monkeypatch.setattr(cli, "discover_commands", lambda: [broken])
    assert cli.main(["train"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("pdfs: error: command 'train' is unavailable: No module named 'torch'")
    assert "[train]" in err


def test_pdfs_error_rejects_exit_code_zero():
    with pytest.raises(ValueError):
        PdfsError("x", exit_code=0)


def test_host_package_does_not_import_torch():
    code = "import sys, pdfs_host.cli, pdfs_train; cli = pdfs_host.cli.build_parser(); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
