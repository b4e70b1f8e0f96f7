"""Arrival order across receiver threads.

A trial receives from two sources at once: the board's frames (read, stamped and queued
by the device's reader thread) and the tracker's fixes (kernel-stamped datagrams the trial
reads itself), and logs them merged by stamp. Stamps alone are not enough: the reader
stamps a chunk, then decodes it and queues its frames, so for a moment a frame with an
early stamp is not in the queue yet while fixes that arrived after it are in hand.
:class:`ArrivalOrder` closes that gap: a receiver thread stamps through :meth:`stamp` and
calls :meth:`done` once everything it stamped is queued, and :meth:`horizon` is a time
before which nothing stamped can still be missing from the queue. Items stamped before
the horizon can be taken in stamp order; later ones wait for the next look.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Hashable


class ArrivalOrder:
    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._lock = threading.Lock()
        self._in_hand: dict[Hashable, float] = {}

    def stamp(self, source: Hashable) -> float:
        """The arrival time of what ``source`` just read; it is in hand until :meth:`done`."""
        with self._lock:
            t = self.clock()
            self._in_hand.setdefault(source, t)
            return t

    def done(self, source: Hashable) -> None:
        """Everything ``source`` stamped so far has been queued."""
        with self._lock:
            self._in_hand.pop(source, None)

    def horizon(self) -> float:
        """Every item stamped earlier than this has been queued (take it before draining)."""
        with self._lock:
            now = self.clock()
            return min(self._in_hand.values(), default=now)
