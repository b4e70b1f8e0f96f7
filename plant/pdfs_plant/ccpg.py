"""cpg_v1 stepped many milliseconds per call in C (`csrc/cpg_step.c`), via ctypes.

`Cpg.advance` (cpg.py) runs each masked fish until it has taken its step limit or its lead phase
wraps; in NumPy that is one call per millisecond for all fish, in C one call per servo chunk.
The NumPy step (`Cpg._step`) stays the oracle (tests/plant/test_cpg_advance.py: the same state
to float rounding, the same steps taken and wraps, over long runs with gait changes, queues
and stops). Built on first use like the plant kernel (cstep.py: the system C compiler,
`-O2 -fno-fast-math -ffp-contract=off -fno-math-errno`, no -march; cached under the same root,
`cpg_step/<key>/cpg_step.so`); `load()` raises `PlantBackendUnavailable` when it cannot be
built, and the CPG then steps in NumPy (`engine.resolve_backend`'s choice: with
PDFS_PLANT_BACKEND=python it always does).
"""

from __future__ import annotations

import ctypes
import platform
import threading
from pathlib import Path

import numpy as np

from pdfs_core import cbuild

from .cstep import PlantBackendUnavailable

__all__ = ["load", "advance"]

SOURCE = Path(__file__).resolve().parent / "csrc" / "cpg_step.c"
ABI = 1
FLAGS = ["-O2", "-fno-fast-math", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared"]

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None


class _Consts(ctypes.Structure):
    """cpg_consts (cpg_step.c)."""
    _fields_ = [(k, ctypes.c_double) for k in ("a", "a_stop", "w", "dt", "lag", "two_pi")]


def load() -> ctypes.CDLL:
    """The loaded library (built on first use). Raises PlantBackendUnavailable."""
    global _lib
    with _lock:
        if _lib is None:
            cc = cbuild.compiler(PlantBackendUnavailable)
            path = cbuild.build_cached("cpg_step", SOURCE, cc, FLAGS, [platform.machine().encode()], ["-lm"],
                                       PlantBackendUnavailable)
            lib = cbuild.open_library(path, "cpg_abi", ABI, PlantBackendUnavailable)
            lib.cpg_consts_size.restype = ctypes.c_long
            if lib.cpg_consts_size() != ctypes.sizeof(_Consts):
                raise PlantBackendUnavailable(f"{path}: cpg_consts layout differs from ccpg.py's")
            lib.cpg_advance.argtypes = [ctypes.c_void_p, ctypes.c_int] + [ctypes.c_void_p] * 11
            lib.cpg_advance.restype = None
            _lib = lib
        return _lib


def consts(cpg, lag: float, two_pi: float) -> _Consts:
    return _Consts(cpg.a, cpg.a_stop, cpg.w, cpg.dt, lag, two_pi)


def _p(a: np.ndarray, dtype) -> int:
    if not (a.flags.c_contiguous and a.dtype == dtype):
        raise TypeError(f"cpg_advance needs C-contiguous {np.dtype(dtype).name} arrays, got {a.dtype}")
    return a.ctypes.data


def advance(lib: ctypes.CDLL, c: _Consts, cpg, active: np.ndarray, limit: np.ndarray,
            took: np.ndarray, wrapped: np.ndarray) -> None:
    """One cpg_advance call on `cpg`'s own arrays (bools as uint8 views: NumPy bools are one
    byte, 0 or 1)."""
    lib.cpg_advance(ctypes.byref(c), cpg.n, _p(active.view(np.uint8), np.uint8), _p(limit, np.int64),
                    _p(cpg.x, np.float64), _p(cpg.xd, np.float64), _p(cpg.phi, np.float64),
                    _p(cpg.targets, np.float64), _p(cpg.queued, np.float64),
                    _p(cpg.has_queued.view(np.uint8), np.uint8), _p(cpg.stopping.view(np.uint8), np.uint8),
                    _p(took, np.int64), _p(wrapped.view(np.uint8), np.uint8))
