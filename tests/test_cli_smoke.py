"""Smoke tests of the `pdfs` entry point: version, doctor, error rendering, exit codes."""

from __future__ import annotations

import json
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

import pdfs_host
from pdfs_host import cli, cli_options, commands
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


def invoke(*args: str):
    """`pdfs ARGS...` in this process (click's CliRunner: stdout and stderr apart)."""
    return CliRunner().invoke(cli.pdfs, list(args), prog_name="pdfs")


def test_version_subprocess():
    out = run_pdfs("--version")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"pdfs {pdfs_host.__version__}"


def test_module_entry_point_matches_script():
    out = subprocess.run([sys.executable, "-m", "pdfs_host", "--version"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"pdfs {pdfs_host.__version__}"


def test_version_in_process():
    res = invoke("--version")
    assert res.exit_code == 0
    assert res.stdout.strip() == f"pdfs {pdfs_host.__version__}"


def test_doctor_json_in_process():
    res = invoke("doctor", "--json")
    status = res.exit_code
    report = json.loads(res.stdout)
    assert report["version"] == pdfs_host.__version__
    names = {c["name"] for c in report["checks"]}
    assert {"python", "numpy", "onnxruntime", "mujoco", "torch", "tool-scons"} <= names
    assert status == (0 if report["deploy_complete"] else 1)
    missing = [c["name"] for c in report["checks"] if c["required"] and not c["ok"]]
    assert bool(missing) != report["deploy_complete"]


def test_doctor_reports_the_cpu_int8_features_and_exactness():
    """The CPU's int8 features (what onnxruntime's int8 kernel is here) and onnxruntime vs
    the int8 reference on the shipped model: exact on this CPU, whichever it is."""
    report = json.loads(invoke("doctor", "--json").stdout)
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


def test_bad_option_is_one_line_usage_error():
    res = invoke("doctor", "--no-such-option")
    assert res.exit_code == 2
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdfs: error: unrecognized arguments: --no-such-option")


@pytest.mark.parametrize("argv, words", [
    (["trial", "--log", "x.csv"], "missing option --port (see `pdfs trial --help`)"),
    (["trial", "--port"], "option '--port' requires an argument (see `pdfs trial --help`)"),
    (["trial", "--port", "/dev/null", "--log", "x", "--target", "1", "--horizon", "abc"], "--horizon 'abc'"),
    (["trial", "--port", "/dev/null", "--log", "x", "--target", "1", "--horizon", "5", "--mode", "fast"],
     "--mode 'fast' is not one of"),
    (["metrics"], "missing argument LOG"),
    (["metrics", "a", "b"], "unexpected extra argument (b)"),
    (["train", "bogus"], "STAGE 'bogus' is not one of"),
    (["doctor", "--jso"], "did you mean --json?"),
    (["plant", "sweep", "--bogus"], "(see `pdfs plant sweep --help`)"),
    (["info", "--port", "nosuchscheme://x"], "--port nosuchscheme://x: pyserial opens no nosuchscheme:// URL"),
    (["info", "--port", ""], "--port is empty"),
    (["emulate", "--seed", "x"], "--seed 'x' is not an integer"),
])
def test_click_usage_errors_are_one_line_exit_2(argv, words):
    """click's own usage errors look like every other error: one line, what to do, exit 2."""
    res = invoke(*argv)
    assert res.exit_code == 2, res.output
    assert res.stdout == ""
    assert res.stderr.startswith("pdfs: error: ") and res.stderr.count("\n") == 1 and words in res.stderr


def test_port_accepts_every_pyserial_url_scheme():
    """The shared --port option takes what pyserial's serial_for_url opens; the port is only
    opened (and a missing one reported) after the command's own checks."""
    assert {"socket", "rfc2217", "loop"} <= set(cli_options.pyserial_schemes())
    res = invoke("info", "--port", "loop://")
    assert "pyserial opens no" not in res.stderr


def test_no_command_prints_help_and_fails():
    res = invoke()
    assert res.exit_code == 2
    assert "COMMAND" in res.stderr


def _fake_command(func):
    return click.Command("fake", callback=func, help="test double")


def test_pdfs_error_rendered_once_with_hint_and_exit_code(monkeypatch):
    def boom():
        raise PdfsError("port /dev/ttyX does not exist", hint="pass --port", exit_code=3)

    monkeypatch.setitem(cli.pdfs.commands, "fake", _fake_command(boom))
    res = invoke("fake")
    assert res.exit_code == 3
    assert res.stdout == ""
    assert res.stderr == "pdfs: error: port /dev/ttyX does not exist (pass --port)\n"


def test_keyboard_interrupt_exits_130(monkeypatch):
    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.pdfs.commands, "fake", _fake_command(interrupted))
    res = invoke("fake")
    assert res.exit_code == 130
    assert "interrupted" in res.stderr
    assert res.stderr == "pdfs: interrupted\n"   # one line: no blank line from click before it


def test_command_status_is_exit_code(monkeypatch):
    monkeypatch.setitem(cli.pdfs.commands, "fake", _fake_command(lambda: 4))
    assert invoke("fake").exit_code == 4
    monkeypatch.setitem(cli.pdfs.commands, "fake", _fake_command(lambda: None))
    assert invoke("fake").exit_code == 0
    assert cli.main(["fake"]) == 0   # main(argv) returns the same status (python -m pdfs_host)


def test_broken_pipe_is_not_an_error():
    """`pdfs ... | head`: stdout closed early exits 0 with nothing on stderr."""
    script = venv_bin("pdfs")
    cmd = [str(script)] if script else [sys.executable, "-m", "pdfs_host"]
    for argv in (["emulate", "--help"], ["--help"]):
        proc = subprocess.Popen(cmd + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO_ROOT)
        proc.stdout.close()   # the reader is gone before pdfs writes
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=60) == 0 and err == "", (argv, err)


def test_broken_command_module_does_not_break_the_cli(monkeypatch):
    broken = cli._unavailable("train", ModuleNotFoundError("No module named 'torch'", name="torch"))
    monkeypatch.setitem(cli.pdfs.commands, "train", broken)
    res = invoke("train")
    assert res.exit_code == 1
    err = res.stderr
    assert err.startswith("pdfs: error: command 'train' is unavailable: No module named 'torch'")
    assert "[train]" in err


def test_a_command_module_that_fails_to_import_fails_alone(monkeypatch):
    monkeypatch.setitem(cli.pdfs.lazy, "ghost", ("pdfs_host.commands._no_such_module", "a command whose module is gone"))
    res = invoke("ghost", "--any", "thing")
    assert res.exit_code == 1
    assert res.stderr.startswith("pdfs: error: command 'ghost' is unavailable: No module named")
    assert "ghost" in invoke("--help").stdout and invoke("ports").exit_code == 0


def test_every_command_module_has_its_row_in_the_table_and_its_help():
    """The lazy group's table (names and one-line helps) matches the modules it loads."""
    names = {m.name for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_")}
    assert names == set(commands.COMMANDS)
    listed = invoke("--help").stdout
    for name in sorted(names):
        cmd = cli.pdfs.get_command(None, name)
        assert isinstance(cmd, click.Command) and cmd.name == name
        assert cmd.short_help == commands.COMMANDS[name]
        assert name in listed
        res = invoke(name, "--help")
        assert res.exit_code == 0 and res.stdout.startswith(f"Usage: pdfs {name}"), (name, res.output)


def test_pdfs_error_rejects_exit_code_zero():
    with pytest.raises(ValueError):
        PdfsError("x", exit_code=0)


HEAVY = ("torch", "mujoco", "pdfs_train")


def _imported_after(argv: list[str], cwd: Path) -> tuple[int, list[str], str]:
    code = ("import sys\nfrom pdfs_host.cli import main\nrc = main(sys.argv[1:])\n"
            f"print('HEAVY', [m for m in {HEAVY!r} if m in sys.modules])\nsys.exit(rc)")
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120, cwd=cwd)
    line = out.stdout.strip().splitlines()[-1]
    assert line.startswith("HEAVY "), out.stdout + out.stderr
    return out.returncode, eval(line[len("HEAVY "):]), out.stderr  # noqa: S307 - our own repr of a list of str


def _trial_log(path: Path) -> Path:
    from pdfs_host.protocol.codes import EventCode
    from pdfs_host.trial_log import open_writer

    with open_writer(path, {"target_tank": [1.0, 0.0]}) as w:
        w.write({"kind": "fix", "host_t": -0.1, "fix_t": -0.1, "x_m": 0.0, "y_m": 0.0, "yaw_rad": 0.0})
        w.write({"kind": "event", "host_t": 0.0, "seq": 0, "t_us": 0, "board_t": 0.0,
                 "event": EventCode.TRIAL_STARTED, "value": 2})
        for i in range(101):
            t = i * 0.01
            w.write({"kind": "tel", "host_t": t, "seq": (i + 1) & 0xFF, "t_us": int(round(t * 1e6)), "board_t": t,
                     "tel_seq": i, "power_mw": 2000, "tel_dropped": 0, "flags": 1, "state": 1})
            if i % 5 == 0:
                w.write({"kind": "fix", "host_t": t, "fix_t": t, "x_m": 0.5 * t, "y_m": 0.0, "yaw_rad": 0.0})
        w.write({"kind": "event", "host_t": 1.0, "seq": 102, "t_us": 1_000_000, "board_t": 1.0,
                 "event": EventCode.TRIAL_ENDED, "value": 0})
    return path


@pytest.mark.parametrize("argv", [
    ["--help"], ["--version"], ["info", "--help"], ["trial", "--help"], ["flash", "--help"], ["metrics", "--help"],
    ["plot", "--help"], ["ports"], ["ports", "--help"], ["export", "--help"], ["train", "--help"],
    ["plant", "--help"], ["emulate", "--help"], ["demo", "--help"], ["doctor", "--help"],
])
def test_help_and_deploy_commands_import_no_torch_mujoco_or_training(argv):
    rc, heavy, err = _imported_after(argv, REPO_ROOT)
    assert rc == 0, err
    assert heavy == [], f"`pdfs {' '.join(argv)}` imported {heavy}"


def test_metrics_and_a_failing_trial_import_no_torch_mujoco_or_training(tmp_path):
    log = _trial_log(tmp_path / "t.csv")
    rc, heavy, err = _imported_after(["metrics", str(log), "--json"], tmp_path)
    assert rc == 0, err
    assert heavy == []
    rc, heavy, err = _imported_after(["trial", "--port", "/dev/ttyPDFS_NOPE", "--log", str(tmp_path / "x.csv"),
                                      "--target", "1", "--horizon", "5"], tmp_path)
    assert rc == 1 and "port /dev/ttyPDFS_NOPE does not exist" in err
    assert heavy == []


def test_shell_completion_lists_the_commands_without_importing_them():
    code = ("import os, sys\nfrom pdfs_host.cli import pdfs\n"
            "os.environ.update(_PDFS_COMPLETE='bash_complete', COMP_WORDS='pdfs t', COMP_CWORD='1')\n"
            "try:\n    pdfs.main([], prog_name='pdfs')\nexcept SystemExit:\n    pass\n"
            "print('LOADED', sorted(m for m in sys.modules if m.startswith('pdfs_host.commands.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert "plain,train" in lines and "plain,trial" in lines and "plain,ports" not in lines
    assert lines[-1] == "LOADED []"


def test_shell_completion_script():
    script = venv_bin("pdfs")
    cmd = [str(script)] if script else [sys.executable, "-m", "pdfs_host"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=REPO_ROOT,
                         env=dict(os.environ, _PDFS_COMPLETE="bash_source"))
    assert out.returncode == 0, out.stderr
    assert "_pdfs_completion" in out.stdout and "complete " in out.stdout


def test_shell_completion_of_a_command_option():
    res = CliRunner().invoke(cli.pdfs, [], prog_name="pdfs",
                             env={"_PDFS_COMPLETE": "bash_complete", "COMP_WORDS": "pdfs trial --ho", "COMP_CWORD": "2"})
    assert res.exit_code == 0 and "plain,--horizon" in res.stdout.splitlines()


def test_host_package_does_not_import_torch():
    """Not even with the training package imported and every command module loaded."""
    code = ("import sys, pdfs_host.cli, pdfs_train\n"
            "cmds = [pdfs_host.cli.pdfs.get_command(None, n) for n in pdfs_host.cli.pdfs.list_commands(None)]\n"
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_console_script_is_the_click_group_and_exits_with_the_status():
    """pyproject's `pdfs` script names the group; called as the script calls it (standalone)
    it exits with the same one-line errors and statuses as main(argv)."""
    import tomllib

    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]
    assert project["scripts"]["pdfs"] == "pdfs_host.cli:pdfs" and isinstance(cli.pdfs, click.Group)
    assert "click==8.5.1" in project["dependencies"]
    code = "import sys; sys.argv[0] = 'pdfs'; from pdfs_host.cli import pdfs; pdfs()"
    for argv, rc, first in ((["frobnicate"], 2, "pdfs: error: unknown command 'frobnicate'"),
                            (["metrics", "/nonexistent/log.csv"], 1, "pdfs: error: "),
                            (["--version"], 0, "")):
        out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120,
                             cwd=REPO_ROOT)
        assert out.returncode == rc, (argv, out.stderr)
        assert out.stderr.startswith(first) and out.stderr.count("\n") == (1 if first else 0), (argv, out.stderr)
