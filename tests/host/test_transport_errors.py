"""Opening ports: every failure is one PdfsError naming the fix."""

import os
import socket

import pytest

from pdfs_host.errors import PdfsError
from pdfs_host.transport import Transport


def test_missing_device():
    with pytest.raises(PdfsError, match="does not exist") as e:
        Transport("/dev/ttyPDFS_NOPE")
    assert "pdfs ports" in e.value.hint


def test_busy_port_is_refused(make_peer):
    peer = make_peer()
    with Transport(peer.port):
        with pytest.raises(PdfsError, match="busy") as e:
            Transport(peer.port)
        assert "close the other program" in e.value.hint


def test_nothing_listening_on_socket_url():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(PdfsError, match="nothing is listening"):
        Transport(f"socket://127.0.0.1:{port}")


def test_invalid_url():
    with pytest.raises(PdfsError, match="port"):
        Transport("nosuchscheme://x")


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_permission_denied(make_peer):
    peer = make_peer()
    os.chmod(peer.port, 0o000)
    try:
        with pytest.raises(PdfsError, match="permission") as e:
            Transport(peer.port)
        assert "dialout" in e.value.hint
    finally:
        os.chmod(peer.port, 0o620)


def test_pty_reads_and_writes(make_peer):
    peer = make_peer()
    with Transport(peer.port) as t:
        t.write(b"\x00")
        data = b""
        for _ in range(50):
            data += t.read(0.05)
            if len(data) > 100:
                break
        assert b"\x00" in data   # telemetry frames arrive, delimited
