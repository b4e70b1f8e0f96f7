"""CLI error paths: one clear line on stderr, a non-zero exit, nothing on stdout."""

import pytest
from click.testing import CliRunner

from pdfs_host.cli import pdfs


def run_pdfs(argv):
    """`pdfs ARGV` through click's CliRunner: (exit status, stdout, stderr)."""
    res = CliRunner().invoke(pdfs, argv, prog_name="pdfs")
    return res.exit_code, res.stdout, res.stderr


@pytest.mark.parametrize("argv, code, needle", [
    (["trial", "--port", "/dev/ttyPDFS_NOPE", "--log", "x.csv", "--target", "1", "--horizon", "5",
      "--tracker", "udp://127.0.0.1:0"], 1, "does not exist"),
    # the order a user fixes things: a missing port is said before the tracker is looked for
    # (without --tracker it used to say that no tracker stream is known for the port)
    (["trial", "--port", "/dev/ttyPDFS_NOPE", "--log", "x.csv", "--target", "1", "--horizon", "5"], 1,
     "port /dev/ttyPDFS_NOPE does not exist"),
    (["trial", "--port", "/dev/ttyPDFS_NOPE", "--log", "x.csv", "--target", "1", "--horizon", "5",
      "--tracker", "nope"], 1, "udp://HOST:PORT"),
    (["trial", "--port", "socket://127.0.0.1:1", "--log", "x.csv", "--target", "1", "--horizon", "5",
      "--tracker", "udp://127.0.0.1:0"], 1, "nothing is listening"),
    (["trial", "--port", "/dev/null", "--log", "x.csv", "--target", "a,b", "--horizon", "5"], 2, "--target"),
    (["trial", "--port", "/dev/null", "--log", "x.csv", "--target", "1", "--horizon", "500"], 2, "1..120"),
    (["trial", "--port", "/dev/null", "--log", "x.csv", "--target", "1", "--horizon", "5", "--gait", "2,20"], 2,
     "open-loop"),
    (["trial", "--port", "/dev/null", "--log", "x.csv", "--target", "1", "--horizon", "5", "--mode", "open-loop",
      "--gait", "9,20"], 2, "1..5 Hz"),
    (["trial", "--port", "/dev/null", "--log", "x.csv", "--target", "1", "--horizon", "5", "--tracker", "tcp://a:1"],
     1, "udp://HOST:PORT"),
    (["flash", "--port", "/dev/ttyPDFS_NOPE", "--policy", "x.bin"], 1, "does not exist"),
    (["metrics", "/nonexistent/log.csv"], 1, "does not exist"),
    (["plot", "/nonexistent/log.csv", "-o", "x.png"], 1, "does not exist"),
])
def test_one_line_errors(tmp_path, monkeypatch, argv, code, needle):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_pdfs(argv)
    assert rc == code
    assert out == ""
    assert err.startswith("pdfs: error:") and err.count("\n") == 1 and needle in err


def test_no_board_answering_on_a_silent_port(make_peer, tmp_path):
    peer = make_peer(answer=False)
    rc, _, err = run_pdfs(["trial", "--port", peer.port, "--log", str(tmp_path / "x.csv"), "--target", "1",
                           "--horizon", "5", "--tracker", "udp://127.0.0.1:0"])
    assert rc == 1 and "no board answering" in err and err.count("\n") == 1
    assert not (tmp_path / "x.csv").exists()   # nothing is logged before the handshake


def test_log_not_a_pdfs_log(tmp_path):
    p = tmp_path / "other.csv"
    p.write_text("a,b\n1,2\n")
    rc, _, err = run_pdfs(["metrics", str(p)])
    assert rc == 1
    assert "not a pdfs trial log" in err


def test_ports_lists_registered_emulators(make_peer):
    peer = make_peer()
    rc, out, _ = run_pdfs(["ports"])
    assert rc == 0
    assert peer.port in out and peer.tracker_url in out
