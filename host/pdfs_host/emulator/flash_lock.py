"""The emulator's flash file and the lock that keeps it to one emulator at a time.

The simulated board's flash (the stored policy, the calibration, the crash record) persists
in one file, by default `$XDG_CACHE_HOME/pdfs/emulator-flash.bin` (else `~/.cache/pdfs/`).
Two emulators writing one file would corrupt it, so each holds an exclusive, non-blocking
`flock` on `<file>.lock` for its lifetime; a second one is refused with one error naming the
file and the way out.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from pdfs_host.errors import PdfsError


def default_flash_path() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pdfs" / "emulator-flash.bin"


class FlashLock:
    """The exclusive lock on `<flash>.lock`, held from construction until close()."""

    def __init__(self, flash: Path) -> None:
        lock = open(f"{flash}.lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            raise PdfsError(f"the flash file {flash} is in use by another emulator",
                            hint="stop that emulator, or give this one its own --flash FILE") from None
        self._file = lock

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
