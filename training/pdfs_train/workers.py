"""Where independent pieces of a run go: one process after another, or Ray tasks.

A pool has `imap_unordered(fn, jobs)`: `jobs` is a list of (key, args), each `fn(*args)` a
pure function of its arguments (its own seeds inside), and it yields (key, result) as results
come in; and `submit(fn, args)` / `result(handle)` for one such task that runs beside the
caller's own work (on a Ray worker; in the serial pool, when its result is asked for). The results do not depend on the pool, only their order does; callers put them in
place by key.

  SerialPool()                          in this process, in order (no Ray needed)
  RayPool(workers=W)                    a local Ray (`ray.init` on this machine's CPUs, no
                                        dashboard), at most W tasks at once
  RayPool(workers=W, address="H:P")     joins a running cluster (`ray start --head`)

Ray retries a task whose worker process died (`max_retries`), and a task is a pure function
of its arguments, so a retried task returns what the first attempt would have. Ctrl-C in the
driver cancels the tasks still running and stops Ray before it propagates.
"""

from __future__ import annotations

import os
import socket

MAX_RETRIES = 3
"""attempts after the first for a task whose worker process died (Ray's own default)"""


class WorkersError(RuntimeError):
    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        self.hint = hint


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


class SerialPool:
    kind = "serial"
    workers = 1
    address = None

    def imap_unordered(self, fn, jobs):
        for key, args in jobs:
            yield key, fn(*args)

    def submit(self, fn, args):
        """One task to run beside the caller's work; `result` returns what fn(*args) returns.
        Here it runs when its result is asked for."""
        return (fn, args)

    def result(self, handle):
        fn, args = handle
        return fn(*args)

    def hosts(self, cls, args_list):
        """Long-lived objects (one per args), called with `call`: here, in this process."""
        return [cls(*args) for args in args_list]

    def call(self, hosts, method: str, args_list) -> list:
        return [getattr(h, method)(*args) for h, args in zip(hosts, args_list)]

    def release(self, hosts) -> None:
        pass

    def close(self) -> None:
        pass

    def describe(self) -> dict:
        return {"pool": self.kind, "workers": self.workers}


def check_address(address: str, timeout_s: float = 3.0) -> None:
    """One clear error for an address nothing listens on (ray.init would wait a minute)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise WorkersError(f"--ray {address!r} is not HOST:PORT", hint="the address `ray start --head` printed, e.g. 10.0.0.5:6379")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise WorkersError(f"no Ray cluster at {address} ({exc.strerror or exc})",
                           hint="start one with `ray start --head` there, or leave --ray out to run locally") from None


class RayPool:
    kind = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None, log=None):
        try:
            import ray
        except ImportError:
            raise WorkersError("Ray is not installed", hint="pip install -e '.[ray]'") from None
        self._ray = ray
        self.address = address
        if address:
            check_address(address)
            try:
                ray.init(address=address, include_dashboard=False, log_to_driver=True, ignore_reinit_error=True)
            except (ConnectionError, RuntimeError) as exc:
                raise _join_error(address, exc) from None
            cpus = int(ray.cluster_resources().get("CPU", 1))
        else:
            cpus = int(workers or os.cpu_count() or 1)
            # address="local": always a Ray of our own, never a cluster that RAY_ADDRESS or
            # /tmp/ray/ray_current_cluster (left by `ray start`) names
            ray.init(address="local", num_cpus=cpus, include_dashboard=False, log_to_driver=True,
                     ignore_reinit_error=True)
        self.workers = max(1, min(int(workers or cpus), cpus))
        if log is not None:
            where = f"the cluster at {address}" if address else "a local Ray"
            log(f"workers: {self.workers} Ray worker(s) on {where} ({cpus} CPUs)")

    def imap_unordered(self, fn, jobs):
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(fn)
        todo = list(jobs)
        running: dict = {}
        try:
            while todo or running:
                while todo and len(running) < self.workers:
                    key, args = todo.pop(0)
                    running[remote.remote(*args)] = key
                ready, _ = ray.wait(list(running), num_returns=1)
                for ref in ready:
                    key = running.pop(ref)
                    try:
                        res = ray.get(ref)
                    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as exc:
                        raise WorkersError(f"the worker process running piece {key} died {MAX_RETRIES + 1} times "
                                           f"({type(exc).__name__})",
                                           hint="its log is under /tmp/ray/session_latest/logs on that machine") from None
                    yield key, res
        except BaseException:
            for ref in running:
                ray.cancel(ref, force=True)
            raise

    def submit(self, fn, args):
        """One task on a Ray worker (one CPU), started now; `result` waits for it."""
        remote = self._ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(fn)
        return remote.remote(*args)

    def result(self, handle):
        ray = self._ray
        try:
            return ray.get(handle)
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as exc:
            raise WorkersError(f"the worker process running a task died {MAX_RETRIES + 1} times ({type(exc).__name__})",
                               hint="its log is under /tmp/ray/session_latest/logs on that machine") from None

    def hosts(self, cls, args_list):
        """One Ray actor per args (one CPU each), called with `call`; at most `workers` of them
        should be asked for. An actor's process that dies is not restarted: its state (a plant
        mid-episode) cannot be rebuilt, so the call raises and the stage fails."""
        actor = self._ray.remote(num_cpus=1)(cls)
        return [actor.remote(*args) for args in args_list]

    def call(self, hosts, method: str, args_list) -> list:
        try:
            return self._ray.get([getattr(h, method).remote(*args) for h, args in zip(hosts, args_list)])
        except self._ray.exceptions.ActorDiedError as exc:
            raise WorkersError(f"a Ray actor died during `{method}` ({type(exc).__name__})",
                               hint="run the stage again (with --resume for --seeds)") from None

    def release(self, hosts) -> None:
        for h in hosts:
            self._ray.kill(h)

    def close(self) -> None:
        if self._ray.is_initialized():
            self._ray.shutdown()

    def describe(self) -> dict:
        return {"pool": self.kind, "workers": self.workers, "address": self.address}


def _join_error(address: str, exc: BaseException) -> WorkersError:
    text = f"{exc} {exc.__cause__ or ''}"
    if "InvalidAuthToken" in text or "AuthenticationError" in text or "auth" in text.lower():
        return WorkersError(f"the Ray cluster at {address} refused this driver's token",
                            hint="set RAY_AUTH_MODE=token and the cluster's token (~/.ray/auth_token or "
                                 "RAY_AUTH_TOKEN, as on the head), see docs/training.md, On a cluster")
    return WorkersError(f"could not join the Ray cluster at {address} ({str(exc).splitlines()[0]})",
                        hint="`ray status` on the head says whether it runs; the Ray versions must match")


def make_pool(workers: int | None, address: str | None, log=print):
    """RayPool where Ray is installed (or an address asks for it), else SerialPool with a note."""
    if workers is not None and workers < 1:
        raise WorkersError(f"--workers {workers} is not a positive number", hint="use 1 or more")
    if address is None and workers == 1:
        return SerialPool()
    if not ray_available():
        if address:
            raise WorkersError(f"--ray {address} needs Ray, which is not installed", hint="pip install -e '.[ray]'")
        log("workers: Ray is not installed; running one piece after another (pip install -e '.[ray]' to run them in parallel)")
        return SerialPool()
    return RayPool(workers, address, log=log)
