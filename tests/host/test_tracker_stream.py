"""The UDP tracker stream (contracts.md 8)."""

import math
import socket
import sys
import time

import pytest

from pdfs_host.errors import PdfsError
from pdfs_host.tracker import TrackerStream, parse_line, parse_url


def test_parse_line():
    f = parse_line("12.5 1.0 -2.0 3.5 extra fields 7", 9.0)
    assert (f.t, f.x, f.y, f.host_t) == (12.5, 1.0, -2.0, 9.0)
    assert f.yaw == pytest.approx(3.5 - 2 * math.pi)
    assert parse_line("# comment", 0) is None and parse_line("   ", 0) is None
    with pytest.raises(ValueError):
        parse_line("1 2 3", 0)
    with pytest.raises(ValueError):
        parse_line("1 2 nan 0", 0)
    assert parse_line("0 0 0 -3.141592653589793", 0).yaw == pytest.approx(math.pi)


def test_bad_urls():
    for url in ("tcp://1.2.3.4:5", "udp://nohostport", "127.0.0.1:5"):
        with pytest.raises(PdfsError, match="udp://HOST:PORT"):
            parse_url(url)


def test_receives_fixes_and_counts_bad_lines():
    with TrackerStream("udp://127.0.0.1:0") as tr:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        addr = tr.address
        tx.sendto(b"1.0 0.5 0.25 0.1\n", addr)
        tx.sendto(b"# hello\n", addr)
        tx.sendto(b"garbage\n", addr)
        tx.sendto(b"1.05 0.6 0.3 0.2\n1.1 0.7 0.35 0.3\n", addr)
        fixes = []
        for _ in range(50):
            fixes += tr.read(0.05)
            if len(fixes) >= 3:
                break
        tx.close()
        assert [f.t for f in fixes] == [1.0, 1.05, 1.1]
        assert tr.bad_lines == 1


def test_port_in_use():
    with TrackerStream("udp://127.0.0.1:0") as tr:
        host, port = tr.address
        with pytest.raises(PdfsError, match="cannot receive"):
            TrackerStream(f"udp://127.0.0.1:{port}")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="kernel receive stamps (SO_TIMESTAMPNS) are Linux's")
def test_host_t_is_the_arrival_not_the_read():
    # a fix read late still carries the time its datagram arrived (the trial merges fixes
    # with the board's frames by arrival)
    with TrackerStream("udp://127.0.0.1:0") as tr:
        assert tr.kernel_stamps
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sent = time.monotonic()
        tx.sendto(b"1.0 0.5 0.25 0.1\n", tr.address)
        tx.close()
        time.sleep(0.2)
        read_at = time.monotonic()
        fixes = tr.read(0.5)
        assert len(fixes) == 1
        assert sent - 0.001 <= fixes[0].host_t <= sent + 0.05 < read_at


_FRESH_PROCESS = r"""
import socket, sys, time
from pdfs_host.tracker import TrackerStream
with TrackerStream("udp://127.0.0.1:0") as tr:
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = time.monotonic()
    tx.sendto(b"1.0 0.5 0.25 0.1\n", tr.address)      # at once: the kernel's switch-on race
    time.sleep(0.05)
    (fix,) = tr.read(0.5)
    print(tr.kernel_stamps, round(fix.host_t - sent, 4))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="kernel receive stamps (SO_TIMESTAMPNS) are Linux's")
def test_the_first_datagram_of_a_fresh_process_is_stamped_on_arrival():
    # Linux switches receive stamping on lazily (deferred work): without the probe in
    # TrackerStream, a datagram sent right after the socket opened was stamped at the read in
    # about 1 fresh process in 25 on this machine, and once in CI (host_t 0.2 s late)
    import subprocess

    for _ in range(12):
        out = subprocess.run([sys.executable, "-c", _FRESH_PROCESS], capture_output=True,
                             text=True, timeout=30, check=True).stdout.split()
        assert out[0] == "True", out
        assert float(out[1]) < 0.02, out


def test_an_injected_clock_stamps_at_the_read():
    now = [42.0]
    with TrackerStream("udp://127.0.0.1:0", clock=lambda: now[0]) as tr:
        assert not tr.kernel_stamps          # kernel stamps convert to time.monotonic only
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.sendto(b"1.0 0.5 0.25 0.1\n", tr.address)
        tx.close()
        fixes = []
        for _ in range(50):
            fixes += tr.read(0.05)
            if fixes:
                break
        assert fixes[0].host_t == 42.0


def test_realtime_offset_is_stable_and_matches_the_clocks():
    """The kernel stamps' conversion to time.monotonic: the bracketed offset agrees with a
    plain reading of the two clocks and varies far less than a tracker period between reads."""
    import time as _time

    from pdfs_host.tracker import realtime_offset

    a, b = realtime_offset(), realtime_offset()
    assert abs(a - b) < 1e-3
    assert abs(a - (_time.time() - _time.monotonic())) < 5e-3
