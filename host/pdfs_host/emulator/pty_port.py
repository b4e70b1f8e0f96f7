"""The emulated board's serial port: a raw pseudo-terminal, and optionally a TCP socket.

`PtyPort` opens a pty pair, puts it in raw mode at once (else the line discipline echoes
and rewrites bytes, /work/shared/notes/serial-and-pty.md), and keeps its own descriptor of
the slave side open so the port stays usable across host sessions (no EIO when the host
closes it). The host opens the slave path (`PtyPort.path`) with pyserial like any port.

A pty moves bytes instantly whatever the baud rate: the pacing at the modelled baud rate is
done by the firmware's simulated UART (sim HAL), and the runner moves bytes between it and
these ports.

`TcpPort` listens on 127.0.0.1 (unless another address is given) and serves one client at
a time (pyserial URL `socket://127.0.0.1:PORT`); a second client is told the port is busy
and closed, as an exclusively opened serial port would refuse it.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import termios
import tty

from pdfs_host.errors import PdfsError


def _set_nonblocking(fd: int) -> None:
    flags = fcntl.fcntl(fd, fcntl.F_GETFL)
    fcntl.fcntl(fd, fcntl.F_SETFL, flags | os.O_NONBLOCK)


class PtyPort:
    """A raw pseudo-terminal whose slave side is the board's serial port."""

    def __init__(self) -> None:
        try:
            self._master, self._slave = os.openpty()
        except OSError as exc:
            raise PdfsError(f"cannot open a pseudo-terminal: {exc}",
                            hint="is /dev/ptmx available (mount devpts)?") from exc
        tty.setraw(self._slave, termios.TCSANOW)
        _set_nonblocking(self._master)
        self.path = os.ttyname(self._slave)
        self.closed = False

    def fileno(self) -> int:
        return self._master

    def write_fileno(self) -> int:
        return self._master

    def read(self, max_bytes: int) -> bytes:
        """Bytes the host wrote, up to max_bytes; b"" when there are none."""
        if max_bytes <= 0 or self.closed:
            return b""
        try:
            return os.read(self._master, max_bytes)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:     # no slave open (cannot happen while we hold it)
                return b""
            raise

    def write(self, data: bytes) -> int:
        """Writes what the pty accepts now (it holds about 20 KiB unread); returns the count."""
        if not data or self.closed:
            return 0
        try:
            return os.write(self._master, data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                return 0
            raise

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


class TcpPort:
    """A TCP listener that carries the same UART bytes to one client at a time."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.host = host
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listener.bind((host, port))
        except OSError as exc:
            self._listener.close()
            raise PdfsError(f"cannot listen on tcp {host}:{port}: {exc.strerror}",
                            hint="choose another --tcp port, or stop what uses it") from exc
        self._listener.listen(2)
        self._listener.setblocking(False)
        self.port = self._listener.getsockname()[1]
        self.url = f"socket://{host}:{self.port}"
        self._client: socket.socket | None = None
        self.clients_served = 0
        self.closed = False

    def filenos(self) -> list[int]:
        fds = [self._listener.fileno()]
        if self._client is not None:
            fds.append(self._client.fileno())
        return fds

    def write_fileno(self) -> int | None:
        return self._client.fileno() if self._client is not None else None

    @property
    def connected(self) -> bool:
        return self._client is not None

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            if self._client is not None:
                try:
                    conn.sendall(b"# pdfs emulator: port busy (another client is connected)\n")
                except OSError:
                    pass
                conn.close()
                continue
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = conn
            self.clients_served += 1

    def _drop_client(self) -> None:
        if self._client is not None:
            try:
                self._client.close()
            except OSError:
                pass
            self._client = None

    def read(self, max_bytes: int) -> bytes:
        if self.closed:
            return b""
        self._accept()
        if self._client is None or max_bytes <= 0:
            return b""
        try:
            data = self._client.recv(max_bytes)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            self._drop_client()
            return b""
        if not data:           # orderly close by the client
            self._drop_client()
        return data

    def write(self, data: bytes) -> int:
        """Sends what the socket accepts now; with no client, the bytes fall on the floor
        (as a board's TX pin with nothing attached) and count as written."""
        if self.closed or not data:
            return 0
        self._accept()
        if self._client is None:
            return len(data)
        try:
            return self._client.send(data)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:
            self._drop_client()
            return len(data)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._drop_client()
        self._listener.close()
