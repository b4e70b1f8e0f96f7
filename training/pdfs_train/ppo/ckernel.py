"""The PPO update in C (`csrc/ppo_step.c`), loaded with ctypes: one call per epoch runs every
mini-batch step (gradient, global-norm clipping, Adam) on the agent's flat float32 buffers, so
the per-call overhead of NumPy / torch (a mini-batch of 64 on two 64x64 MLPs is mostly
overhead) is paid 10 times per update instead of 320 times. `CStep.forward` is the rollout's
forward pass.

Build: on first use, with the system C compiler (`$CC`, else `cc`, `gcc`, `clang`):
`-O2 -fno-fast-math -ffp-contract=off -fno-math-errno -fPIC -shared -march=native` (no
fast-math, no FMA contraction: every float operation is one IEEE single operation in source
order; -march=native only widens the independent lanes, which leaves the bits unchanged;
-fno-math-errno only drops errno). The library goes into a cache folder keyed by the source
hash, the flags, the compiler's version and the CPU (`$PDFS_CACHE_DIR`, else
`$XDG_CACHE_HOME/pdfs`, else `~/.cache/pdfs`), `ppo_step/<key>/ppo_step.so`. `load()` raises
`CKernelUnavailable` with the reason when there is no compiler or the build fails; the trainer
then logs one warning and uses autograd (`trainer.make_step`).
`tests/training/test_ppo_ckernel.py` checks it against autograd + torch.optim.Adam.
"""

from __future__ import annotations

import ctypes
import platform
import tempfile
import threading
from pathlib import Path

import numpy as np
import torch

from pdfs_core import cbuild
from pdfs_train.ppo.agent import Adam, Agent

SOURCE = Path(__file__).resolve().parent / "csrc" / "ppo_step.c"
ABI = 1
BASE_FLAGS = ["-O2", "-fno-fast-math", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared", "-Wno-psabi"]

_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_lib_path: Path | None = None


class CKernelUnavailable(RuntimeError):
    """The C kernel cannot be built or loaded here (the message says why)."""


cache_root = cbuild.cache_root
_run = cbuild.run


def _compiler() -> str:
    return cbuild.compiler(CKernelUnavailable)


def _cpu_id() -> str:
    """What -march=native compiles for: the CPUID features (pdfs_core.cpu_features reads the
    instruction itself, so a process under qemu-user gets the emulated CPU's, where the host's
    /proc/cpuinfo would name the host's and a library built for it could fault), plus the
    /proc/cpuinfo lines where there is no CPUID (arm64)."""
    parts = []
    try:
        from pdfs_core import cpu_features

        parts.append(repr(sorted(cpu_features.int8_features().items())))
    except Exception as e:  # the cache key only: never fail the build over it
        parts.append(f"no cpu_features: {e}")
    if platform.machine().lower() not in ("x86_64", "amd64"):
        try:
            with open("/proc/cpuinfo") as f:
                lines = [ln for ln in f if ln.startswith(("model name", "flags", "Features", "CPU part"))]
            parts.append("".join(sorted(set(lines))))
        except OSError:
            parts.append(platform.processor())
    return "\n".join(parts)


def _flags(cc: str, native: bool) -> list[str]:
    """BASE_FLAGS + -march=native where wanted and the compiler takes it."""
    if not native:
        return list(BASE_FLAGS)
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "p.c"
        probe.write_text("int f(void) { return 0; }\n")
        r = _run([cc, "-march=native", "-c", str(probe), "-o", str(Path(tmp) / "p.o")])
    return BASE_FLAGS + (["-march=native"] if r.returncode == 0 else [])


def build(native: bool = True, root: Path | None = None) -> Path:
    """The cached shared library (under `root`, default cache_root()), compiled if missing;
    native=False builds for the compiler's baseline target (tests: the bits must not change).
    Raises CKernelUnavailable."""
    cc = _compiler()
    return cbuild.build_cached("ppo_step", SOURCE, cc, _flags(cc, native),
                               [_cpu_id().encode(), platform.machine().encode()], ["-lm"], CKernelUnavailable, root)


def open_library(path: Path) -> ctypes.CDLL:
    """ctypes handle on a built library, with the argument types declared."""
    lib = cbuild.open_library(path, "ppo_abi", ABI, CKernelUnavailable)
    f, i, d, lg, fp = ctypes.c_float, ctypes.c_int, ctypes.c_double, ctypes.c_long, ctypes.c_void_p
    lib.ppo_epoch.argtypes = [i, i, i, i, i, fp, fp, fp, fp, fp, fp, fp, fp, fp, fp, f, f, f, i, d, d, d, d, d, lg]
    lib.ppo_epoch.restype = i
    lib.ppo_grad.argtypes = [i, i, i, i, fp, fp, fp, fp, fp, fp, fp, fp, f, f, f, i, fp, fp, fp]
    lib.ppo_grad.restype = i
    lib.ppo_forward.argtypes = [i, i, i, i, fp, fp, fp, fp]
    lib.ppo_forward.restype = i
    lib.ppo_param_count.argtypes = [i, i, i]
    lib.ppo_param_count.restype = lg
    lib.ppo_tanh_n.argtypes = [fp, fp, lg]
    lib.ppo_tanh_n.restype = None
    return lib


def load() -> ctypes.CDLL:
    """The loaded library (built on first use). Raises CKernelUnavailable."""
    global _lib, _lib_path
    with _lock:
        if _lib is None:
            path = build()
            _lib, _lib_path = open_library(path), path
        return _lib


def library_path() -> Path | None:
    return _lib_path


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def _f32c(a, name: str, shape: tuple) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float32)
    if a.shape != shape:
        raise ValueError(f"{name} has shape {a.shape}, expected {shape}")
    return a


def tanh(x: np.ndarray) -> np.ndarray:
    """The kernel's tanh (tests)."""
    lib = load()
    x = np.ascontiguousarray(x, dtype=np.float32)
    y = np.empty_like(x)
    lib.ppo_tanh_n(_ptr(x), _ptr(y), x.size)
    return y


class CStep:
    """Mini-batch PPO steps on `agent.theta` with `opt`'s moments, in C."""

    def __init__(self, agent: Agent, opt: Adam, lib: ctypes.CDLL | None = None):
        self.lib = lib or load()
        self.agent, self.opt = agent, opt
        self.O, self.H, self.A = agent.obs_dim, agent.hidden, agent.act_dim
        if self.H % 8 or self.A > 16:
            raise CKernelUnavailable(f"the C kernel needs hidden % 8 == 0 and act_dim <= 16 (got {self.H}, {self.A})")
        n = self.lib.ppo_param_count(self.O, self.H, self.A)
        if n != agent.theta.numel():
            raise CKernelUnavailable(f"parameter layout mismatch: C {n}, agent {agent.theta.numel()}")
        for t in (agent.theta, agent.grad, opt.m, opt.v):
            if not (t.is_contiguous() and t.dtype.is_floating_point and t.element_size() == 4):
                raise CKernelUnavailable("agent / Adam buffers must be contiguous float32")
        self.theta = agent.theta.numpy()
        self.grad = agent.grad.numpy()
        self.m = opt.m.numpy()
        self.v = opt.v.numpy()

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean (B, A), value (B,)) as Agent.forward, for normalised observations x (B, O)."""
        xn = _f32c(x.numpy() if isinstance(x, torch.Tensor) else x, "x", (np.shape(x)[0], self.O))
        B = xn.shape[0]
        mu, v = np.empty((B, self.A), np.float32), np.empty(B, np.float32)
        rc = self.lib.ppo_forward(self.O, self.H, self.A, B, _ptr(self.theta), _ptr(xn), _ptr(mu), _ptr(v))
        if rc != 0:
            raise RuntimeError(f"ppo_forward failed ({rc})")
        return torch.from_numpy(mu), torch.from_numpy(v)

    def grad_only(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss):
        """Gradient into agent.grad for one mini-batch (normalised advantages); (ratio, logratio)."""
        return self.grad_stats(x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss)[2:]

    def grad_stats(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss):
        """As grad_only, returning (pg_loss, v_loss, ratio, logratio) as Agent.grad_autograd does."""
        B = np.shape(x)[0]
        x = _f32c(x, "x", (B, self.O))
        act = _f32c(act, "act", (B, self.A))
        old_lp, adv, ret, old_v = (_f32c(t, nm, (B,)) for t, nm in ((old_lp, "old_lp"), (adv, "adv"), (ret, "ret"), (old_v, "old_v")))
        ratio, logratio, losses = np.empty(B, np.float32), np.empty(B, np.float32), np.empty(2, np.float64)
        rc = self.lib.ppo_grad(self.O, self.H, self.A, B, _ptr(self.theta), _ptr(self.grad), _ptr(x), _ptr(act),
                               _ptr(old_lp), _ptr(adv), _ptr(ret), _ptr(old_v), clip_coef, ent_coef, vf_coef,
                               int(bool(clip_vloss)), _ptr(ratio), _ptr(logratio), _ptr(losses))
        if rc != 0:
            raise RuntimeError(f"ppo_grad failed ({rc})")
        return float(losses[0]), float(losses[1]), ratio, logratio

    def epoch(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, max_grad_norm) -> None:
        """Mini-batch steps over x (k, B, O) ... old_v (k, B), in order; Adam's t advances by k."""
        k, B = np.shape(x)[:2]
        x = _f32c(x, "x", (k, B, self.O))
        act = _f32c(act, "act", (k, B, self.A))
        old_lp, adv, ret, old_v = (_f32c(t, nm, (k, B)) for t, nm in ((old_lp, "old_lp"), (adv, "adv"), (ret, "ret"), (old_v, "old_v")))
        o = self.opt
        rc = self.lib.ppo_epoch(self.O, self.H, self.A, B, k, _ptr(self.theta), _ptr(self.grad), _ptr(self.m), _ptr(self.v),
                                _ptr(x), _ptr(act), _ptr(old_lp), _ptr(adv), _ptr(ret), _ptr(old_v),
                                clip_coef, ent_coef, vf_coef, int(bool(clip_vloss)), float(max_grad_norm),
                                float(o.lr), float(o.b1), float(o.b2), float(o.eps), int(o.t))
        if rc != 0:
            raise RuntimeError(f"ppo_epoch failed ({rc})")
        o.t += k

    def step(self, x, act, old_lp, adv, ret, old_v, clip_coef, ent_coef, vf_coef, clip_vloss, max_grad_norm) -> None:
        """One mini-batch step (epoch with k = 1)."""
        self.epoch(*(np.asarray(t)[None] for t in (x, act, old_lp, adv, ret, old_v)), clip_coef, ent_coef, vf_coef,
                   clip_vloss, max_grad_norm)
