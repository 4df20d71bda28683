"""Where independent training jobs run: in this process, a local process pool, or a Ray cluster.

Every executor has one method, :meth:`Executor.run`: call a picklable top-level ``fn`` on each job
and return the results in job order, calling ``poll()`` about twice a second meanwhile (the
pipeline updates its progress bars from the jobs' progress files there).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import threading
from collections.abc import Callable, Sequence
from typing import Any

from mesh.errors import MeshError

EXECUTORS = ("local", "ray")


class ExecutorError(MeshError):
    """The executor cannot be set up (Ray missing, cluster unreachable, bad worker count)."""


class Executor:
    """Runs jobs; subclasses implement :meth:`run`."""

    name = "executor"

    def run(self, fn: Callable[[Any], Any], jobs: Sequence[Any], poll: Callable[[], None] | None = None) -> list:
        raise NotImplementedError

    def close(self) -> None:
        pass


class InlineExecutor(Executor):
    """One job after the other in this process (``--workers 1``).

    Each job runs in a worker thread so that ``poll()`` keeps the progress bars live while it trains
    (the job does the work; this thread only waits and polls).
    """

    name = "inline"

    def run(self, fn, jobs, poll=None):
        out = []
        for job in jobs:
            box: dict[str, Any] = {}

            def work(job=job, box=box) -> None:
                try:
                    box["result"] = fn(job)
                except BaseException as exc:  # re-raised in the caller's thread below
                    box["error"] = exc

            thread = threading.Thread(target=work, name="mesh-job", daemon=True)
            thread.start()
            while thread.is_alive():
                thread.join(timeout=0.5)
                if poll:
                    poll()
            if "error" in box:
                raise box["error"]
            out.append(box["result"])
        return out


class ProcessPoolExecutor(Executor):
    """A local pool of ``workers`` spawned processes (the default for several workers)."""

    name = "local"

    def __init__(self, workers: int):
        self.workers = int(workers)

    def run(self, fn, jobs, poll=None):
        if not jobs:
            return []
        with cf.ProcessPoolExecutor(max_workers=min(self.workers, len(jobs)),
                                    mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(fn, job) for job in jobs]
            pending = set(futures)
            while pending:
                _, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                if poll:
                    poll()
            return [f.result() for f in futures]


class RayExecutor(Executor):
    """Jobs as Ray tasks (one CPU each) on the cluster at ``address`` (None: start a local one)."""

    name = "ray"

    def __init__(self, address: str | None = None, cpus_per_job: float = 1.0):
        try:
            import ray  # noqa: PLC0415  ray: optional extra (mesh[ray]), needed only by --executor ray
        except ImportError:
            raise ExecutorError("the ray executor needs Ray: pip install 'ray>=2.9'.") from None
        self.ray = ray
        self.cpus_per_job = float(cpus_per_job)
        self._started = False
        if not ray.is_initialized():
            try:
                # Ray starts its workers at nice 15 by default: on a busy machine they then get almost
                # no CPU (two 800-step jobs took > 10 min beside 7 busy processes). A cluster we start
                # runs its jobs at the caller's priority; `nice mesh train ...` still lowers it.
                extra = {} if address else {"_system_config": {"worker_niceness": 0}}
                ray.init(address=address, include_dashboard=False, log_to_driver=False,
                         configure_logging=False, **extra)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = address or "a new local cluster"
                raise ExecutorError(f"cannot start or reach the Ray cluster at {where} ({exc}).") from None
            self._started = True

    def run(self, fn, jobs, poll=None):
        if not jobs:
            return []
        ray = self.ray
        remote = ray.remote(num_cpus=self.cpus_per_job, max_retries=0)(fn)
        # a worker may run on another machine: it gets the job's environment overrides (job.env)
        refs = [remote.options(runtime_env={"env_vars": dict(getattr(job, "env", None) or {})}).remote(job)
                for job in jobs]
        pending = list(refs)
        while pending:
            _, pending = ray.wait(pending, num_returns=len(pending), timeout=0.5)
            if poll:
                poll()
        return ray.get(refs)

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False


def make_executor(name: str = "local", address: str | None = None, workers: int = 1) -> Executor:
    """The executor ``name`` (``local`` or ``ray``); ``local`` with one worker runs inline."""
    if name not in EXECUTORS:
        raise ExecutorError(f"unknown executor '{name}'; choose local or ray.")
    if workers < 1:
        raise ExecutorError(f"--workers must be at least 1, got {workers}.")
    if name == "ray":
        return RayExecutor(address)
    if address:
        raise ExecutorError("--address is only for --executor ray.")
    return InlineExecutor() if workers == 1 else ProcessPoolExecutor(workers)


__all__ = ["EXECUTORS", "Executor", "ExecutorError", "InlineExecutor", "ProcessPoolExecutor", "RayExecutor",
           "make_executor"]
