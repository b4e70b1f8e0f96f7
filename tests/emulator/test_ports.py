"""The emulator's ports: a raw pty (every byte value passes unchanged, both ways, across
host reopenings) and the optional loopback TCP socket (one client at a time)."""

from __future__ import annotations

import socket
import time

import serial

from pdfs_host.emulator.pty_port import PtyPort, TcpPort

ALL_BYTES = bytes(range(256)) * 4


def _read_until(reader, n: int, timeout: float = 2.0) -> bytes:
    out = bytearray()
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        chunk = reader()
        if chunk:
            out += chunk
        else:
            time.sleep(0.001)
    return bytes(out)


def test_pty_is_raw_both_ways_and_survives_reopen():
    port = PtyPort()
    try:
        for _ in range(2):                               # a second host session works too
            with serial.Serial(port.path, 115200, timeout=0, exclusive=True) as host:
                host.write(ALL_BYTES)
                got = _read_until(lambda: port.read(4096), len(ALL_BYTES))
                assert got == ALL_BYTES                  # no echo, no CR/LF or ^C processing
                sent = 0
                while sent < len(ALL_BYTES):
                    sent += port.write(ALL_BYTES[sent:])
                back = _read_until(lambda: host.read(4096), len(ALL_BYTES))
                assert back == ALL_BYTES
        assert port.read(10) == b""                       # nothing echoed back to us
    finally:
        port.close()


def test_pty_write_without_a_reader_does_not_block():
    port = PtyPort()
    try:
        total = 0
        for _ in range(100):
            n = port.write(b"x" * 4096)
            total += n
            if n == 0:
                break
        assert 0 < total < 100 * 4096                    # it fills, then refuses instead of blocking
    finally:
        port.close()


def test_tcp_serves_one_client_at_a_time_on_loopback():
    tcp = TcpPort(0)
    try:
        assert tcp.host == "127.0.0.1" and tcp.url == f"socket://127.0.0.1:{tcp.port}"
        a = socket.create_connection(("127.0.0.1", tcp.port))
        a.sendall(ALL_BYTES)
        assert _read_until(lambda: tcp.read(4096), len(ALL_BYTES)) == ALL_BYTES
        b = socket.create_connection(("127.0.0.1", tcp.port))
        b.settimeout(2.0)
        tcp.read(1)                                       # accepts and turns b away
        assert b"busy" in b.recv(200)
        assert tcp.write(b"\x00\x01\x02") == 3
        a.settimeout(2.0)
        assert a.recv(10) == b"\x00\x01\x02"
        a.close()
        _read_until(lambda: tcp.read(10), 1, timeout=0.2)    # notices the close
        assert not tcp.connected
        c = socket.create_connection(("127.0.0.1", tcp.port))
        c.sendall(b"again")
        assert _read_until(lambda: tcp.read(10), 5) == b"again"
        c.close()
        b.close()
    finally:
        tcp.close()


def test_pyserial_socket_url_reaches_the_tcp_port():
    tcp = TcpPort(0)
    try:
        with serial.serial_for_url(tcp.url, timeout=0) as host:
            host.write(b"\x00hello\x00")
            assert _read_until(lambda: tcp.read(100), 7) == b"\x00hello\x00"
    finally:
        tcp.close()
