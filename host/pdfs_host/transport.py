"""The byte link to a board: a serial device path or any pyserial URL (``socket://``,
``loop://``, ``rfc2217://``...), opened exclusively.

Every failure to open, read or write becomes one :class:`PdfsError` that names the fix
(port busy, permission, not found, nothing listening). Pseudo-terminals (the emulator)
lack the modem-control ioctls: they are tolerated here and by pyserial.
"""

from __future__ import annotations

import errno
import os
import select
import time

import serial

from pdfs_host.errors import PdfsError

DEFAULT_BAUD = 115200


def _is_url(port: str) -> bool:
    return "://" in port


def _open_error(port: str, exc: Exception) -> PdfsError:
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EBUSY) or "exclusively lock" in text:
        return PdfsError(f"port {port} is busy: another program has it open",
                         hint="close the other program (another pdfs, a serial monitor) and retry")
    if code in (errno.EACCES, errno.EPERM):
        return PdfsError(f"no permission to open {port}",
                         hint="add yourself to the 'dialout' group (sudo usermod -aG dialout $USER) and log in again")
    if code in (errno.ENOENT, errno.ENODEV, errno.ENXIO):
        return PdfsError(f"port {port} does not exist",
                         hint="`pdfs ports` lists the serial ports; `pdfs emulate` prints the emulator's port")
    if code == errno.ECONNREFUSED or "Connection refused" in text:
        return PdfsError(f"nothing is listening at {port}",
                         hint="start the emulator or the serial bridge first, and check host and port")
    if code == errno.ENOTTY or "Could not configure port" in text:
        return PdfsError(f"{port} is not a serial port",
                         hint="pass the board's serial device (`pdfs ports`) or the emulator's port")
    if isinstance(exc, ValueError) or "invalid URL" in text or "expected" in text and _is_url(port):
        return PdfsError(f"invalid port {port!r}: {exc}",
                         hint="pass a device path (/dev/ttyACM0) or a pyserial URL (socket://HOST:PORT)")
    return PdfsError(f"cannot open port {port}: {exc}",
                     hint="check the cable and the port name (`pdfs ports`)")


class Transport:
    """An open, exclusive byte link. ``read(timeout)`` returns what arrived (maybe b"")."""

    def __init__(self, port: str, baudrate: int = DEFAULT_BAUD, write_timeout: float = 2.0):
        self.port = port
        self.baudrate = baudrate
        try:
            ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0, write_timeout=write_timeout,
                                        exclusive=True, do_not_open=True)
            ser.dsrdtr = False
            ser.rtscts = False
            ser.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise _open_error(port, exc) from None
        self._ser = ser
        self._fd = self._find_fd(ser)
        self._posix = self._fd is not None and ser.__class__.__module__.endswith("serialposix")
        self.bytes_read = 0
        self.bytes_written = 0

    @staticmethod
    def _find_fd(ser) -> int | None:
        try:
            return ser.fileno()  # posix serial ports and ptys
        except Exception:  # noqa: BLE001 - URL handlers may not have one
            sock = getattr(ser, "_socket", None)
            return sock.fileno() if sock is not None else None

    @property
    def is_open(self) -> bool:
        return self._ser is not None and self._ser.is_open

    def _lost(self, exc: Exception) -> PdfsError:
        return PdfsError(f"lost the connection to {self.port}: {exc}",
                         hint="the board was unplugged or reset, or the emulator stopped; reconnect and retry")

    def read(self, timeout: float) -> bytes:
        """Block up to ``timeout`` s for bytes; return everything available (b"" on timeout)."""
        ser = self._ser
        if ser is None:
            raise PdfsError(f"port {self.port} is closed")
        try:
            if self._fd is not None:
                ready, _, _ = select.select([self._fd], [], [], max(0.0, timeout))
                if not ready:
                    return b""
                if self._posix:
                    # one read of what is there now: pyserial's read(n) keeps reading while
                    # more keeps coming, so under a steady stream one call could run on and
                    # hand over (and be stamped as) a long burst at once
                    try:
                        data = os.read(self._fd, 65536)
                    except (BlockingIOError, InterruptedError):
                        return b""
                    if not data:
                        # readable but empty: the other end of a pty/tty has gone away
                        raise serial.SerialException("device disconnected")
                else:
                    # opened with timeout=0, never changed on this path (setting pyserial's
                    # timeout reconfigures the port on every call)
                    data = ser.read(65536)
            else:
                ser.timeout = timeout
                data = ser.read(ser.in_waiting or 1)
                if data:
                    data += ser.read(ser.in_waiting)
        except (serial.SerialException, OSError) as exc:
            raise self._lost(exc) from None
        self.bytes_read += len(data)
        return data

    def write(self, data: bytes) -> None:
        ser = self._ser
        if ser is None:
            raise PdfsError(f"port {self.port} is closed")
        try:
            ser.write(data)
        except serial.SerialTimeoutException:
            raise PdfsError(f"writing to {self.port} timed out: the link is stalled",
                            hint="check the cable / flow control; the board may be hung (reset it)") from None
        except (serial.SerialException, OSError) as exc:
            raise self._lost(exc) from None
        self.bytes_written += len(data)

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001 - closing a vanished port must not mask the real error
                pass

    def __enter__(self) -> "Transport":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def is_device_path(port: str) -> bool:
    return not _is_url(port) and os.path.exists(port)


def wait_for_port(port: str, timeout: float) -> bool:
    """True once ``port`` exists (a device path) within ``timeout`` s (after a board reset)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _is_url(port) or os.path.exists(port):
            return True
        time.sleep(0.1)
    return False
