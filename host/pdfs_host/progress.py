"""Progress on stderr: a redrawn bar when stderr is a terminal, else a few plain lines
(so logs of CI runs and pipes stay readable). Data never goes here: it goes to stdout."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, label: str, total: float, unit: str = "", stream: TextIO | None = None,
                 steps: int = 4) -> None:
        self.label = label
        self.total = max(total, 1e-12)
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._steps = steps
        self._next_step = 1
        self._last_draw = 0.0
        self._done = False

    def update(self, value: float, extra: str = "") -> None:
        frac = min(1.0, max(0.0, value / self.total))
        if self.tty:
            now = time.monotonic()
            if now - self._last_draw < 0.05 and frac < 1.0:
                return
            self._last_draw = now
            width = 30
            filled = int(round(frac * width))
            bar = "#" * filled + "-" * (width - filled)
            self.stream.write(f"\r{self.label} [{bar}] {frac * 100:5.1f}% {extra}\x1b[K")
            self.stream.flush()
        else:
            while self._next_step <= self._steps and frac >= self._next_step / self._steps:
                pct = 100 * self._next_step // self._steps
                self.stream.write(f"{self.label}: {pct}% {extra}".rstrip() + "\n")
                self.stream.flush()
                self._next_step += 1

    def done(self, message: str = "") -> None:
        if self._done:
            return
        self._done = True
        if self.tty:
            self.stream.write("\r\x1b[K")
        if message:
            self.stream.write(message + "\n")
        self.stream.flush()


class Status:
    """A one-line status that is redrawn on a terminal and printed every ``period`` s otherwise."""

    def __init__(self, stream: TextIO | None = None, period: float = 5.0) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period = period if not self.tty else 0.1
        self._last = -1e9 if self.tty else time.monotonic()  # plain lines: the first after a period

    def show(self, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < self.period:
            return
        self._last = now
        if self.tty:
            self.stream.write(f"\r{text}\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def clear(self) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


def note(text: str, stream: TextIO | None = None) -> None:
    s = stream if stream is not None else sys.stderr
    s.write(text + "\n")
    s.flush()
