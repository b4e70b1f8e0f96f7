"""C kernels built at first use into a cache (the PPO update, ppo/ckernel.py; the plant's
stepping loop, plant/cstep.py; the plant's CPG, plant/ccpg.py; the emulator's chunk,
emulator/fast_chunk.py) and opened with their ABI checked (`open_library`). Torch-free and
mujoco-free, so all of them can share it.

The cache root is `$PDFS_CACHE_DIR`, else `$XDG_CACHE_HOME/pdfs`, else `~/.cache/pdfs`; a
library lives in `<root>/<name>/<key>/<name>.so`, the key a hash of the source, the flags, the
compiler's version and whatever else the caller says changes the binary. A build writes a
per-process temporary file and renames it into place, so concurrent builders leave one
complete library. Every failure is raised as the caller's own exception type with the reason.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path


def cache_root() -> Path:
    if os.environ.get("PDFS_CACHE_DIR"):
        return Path(os.environ["PDFS_CACHE_DIR"])
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "pdfs"
    return Path.home() / ".cache" / "pdfs"


def run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def compiler(error: type[Exception]) -> str:
    """`$CC`, else the first of cc, gcc, clang on PATH; raises `error` when there is none."""
    if os.environ.get("CC"):
        path = shutil.which(os.environ["CC"])
        if not path:
            raise error(f"$CC={os.environ['CC']!r} is not an executable compiler")
        return path
    for cand in ("cc", "gcc", "clang"):
        path = shutil.which(cand)
        if path:
            return path
    raise error("no C compiler found (cc, gcc, clang; or set $CC)")


def build_cached(name: str, source: Path, cc: str, flags: Sequence[str], key_parts: Sequence[bytes],
                 link_args: Sequence[str], error: type[Exception], root: Path | None = None) -> Path:
    """`<root>/<name>/<key>/<name>.so`, compiled from `source` if missing:
    `cc *flags -o LIB source *link_args`. `key_parts` are hashed after the source, the flags and
    the compiler's version line."""
    if not source.is_file():
        raise error(f"{source} is missing (an install without the package's csrc/ data)")
    ver = run([cc, "--version"]).stdout.splitlines()[:1]
    h = hashlib.sha256()
    for part in (source.read_bytes(), " ".join(flags).encode(), "".join(ver).encode(), *key_parts):
        h.update(part)
        h.update(b"\0")
    out_dir = (root or cache_root()) / name / h.hexdigest()[:16]
    lib = out_dir / f"{name}.so"
    if lib.exists():
        return lib
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise error(f"cannot create the cache folder {out_dir}: {e} (set PDFS_CACHE_DIR)") from e
    tmp = out_dir / f"{name}.{os.getpid()}.tmp.so"
    r = run([cc, *flags, "-o", str(tmp), str(source), *link_args])
    if r.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise error(f"compiling {source.name} with {cc} failed: {r.stderr.strip()[:2000]}")
    os.replace(tmp, lib)   # atomic: concurrent builders leave one complete file
    return lib


def open_library(path: Path, abi_symbol: str, abi: int, error: type[Exception]) -> ctypes.CDLL:
    """ctypes handle on a library `build_cached` made, checked to be the ABI its caller speaks:
    `abi_symbol()` must return `abi`. Raises `error` naming the file when it does not load or
    speaks another ABI; the caller declares its functions' types."""
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as e:
        raise error(f"loading {path} failed: {e}") from e
    got = getattr(lib, abi_symbol)()
    if got != abi:
        raise error(f"{path} has ABI {got}, expected {abi}")
    return lib
