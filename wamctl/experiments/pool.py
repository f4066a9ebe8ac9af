"""Fan independent jobs out: in this process, a local process pool, or a Ray cluster.

An experiment is a few phases of independent jobs (teach one demonstration, reproduce one
trial). A *job* is a module-level function and a dict of keyword arguments, both picklable;
everything random in a job is seeded from its arguments, so the results do not depend on
where or in which order the jobs ran. :meth:`JobPool.map` returns the results in the order of
the jobs, so ``--workers 1`` and ``--workers K`` give identical reports for the same seed.

The process pool uses the ``spawn`` start method: a worker starts from a clean interpreter
(no inherited dispatcher or simulator threads), and each job builds its own lockstep simulator.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from wamctl.errors import ConfigurationError

__all__ = ["JobPool", "default_workers"]


def default_workers() -> int:
    """The CPUs this process may use (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _progress(total: int, desc: str, enabled: bool) -> Any:
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is a dependency; a broken install only loses the bar
        return None
    return tqdm(total=total, desc=desc, unit="job", leave=False, dynamic_ncols=True)


class JobPool:
    """Runs jobs serially (``workers=1``), in ``workers`` processes, or on Ray.

    Parameters
    ----------
    workers : int, optional
        Local processes (default: :func:`default_workers`). 1 runs the jobs in this process.
    ray_address : str, optional
        Run on an existing Ray cluster at this address instead (``"auto"``, ``"local"`` for a
        local instance, or ``ray://host:port``); needs the ``cluster`` extra.
    progress : bool
        Show a tqdm bar per :meth:`map` (on stderr).

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, workers: int | None = None, *, ray_address: str | None = None,
                 progress: bool = True) -> None:
        n = default_workers() if workers is None else int(workers)
        if n < 1:
            raise ConfigurationError(f"workers must be at least 1, got {workers}")
        self.workers = n
        self.ray_address = ray_address
        self.progress = bool(progress)
        self._executor: ProcessPoolExecutor | None = None
        self._ray: Any = None
        self._ray_owned = False
        if ray_address is not None:
            try:
                import ray
            except ImportError:
                raise ConfigurationError(
                    "--ray needs Ray: pip install 'wamctl[cluster]'") from None
            if not ray.is_initialized():
                # the workers import the jobs' modules: give them this process's path
                env = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}}
                if ray_address == "local":
                    ray.init(num_cpus=n, include_dashboard=False, log_to_driver=False,
                             runtime_env=env)
                else:
                    ray.init(address=ray_address, log_to_driver=False)
                self._ray_owned = True
            self._ray = ray

    @property
    def kind(self) -> str:
        """``"serial"``, ``"processes"`` or ``"ray"``."""
        if self._ray is not None:
            return "ray"
        return "serial" if self.workers == 1 else "processes"

    def map(self, fn: Callable[..., Any], jobs: Sequence[dict[str, Any]], *,
            desc: str = "jobs") -> list[Any]:
        """``[fn(**job) for job in jobs]``, fanned out; results in the order of ``jobs``.

        A job that raises stops the map: the first exception (in job order) propagates after
        the jobs already running finish.
        """
        jobs = list(jobs)
        bar = _progress(len(jobs), desc, self.progress and len(jobs) > 1)
        try:
            if self.kind == "serial" or len(jobs) <= 1:
                out = []
                for job in jobs:
                    out.append(fn(**job))
                    if bar is not None:
                        bar.update(1)
                return out
            if self._ray is not None:
                return self._map_ray(fn, jobs, bar)
            return self._map_processes(fn, jobs, bar)
        finally:
            if bar is not None:
                bar.close()

    def _map_processes(self, fn: Callable[..., Any], jobs: list[dict[str, Any]],
                       bar: Any) -> list[Any]:
        if self._executor is None:
            ctx = multiprocessing.get_context("spawn")
            self._executor = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx)
        futures = [self._executor.submit(_call, fn, job) for job in jobs]
        if bar is not None:
            for f in futures:
                f.add_done_callback(lambda _f: bar.update(1))
        return [f.result() for f in futures]

    def _map_ray(self, fn: Callable[..., Any], jobs: list[dict[str, Any]], bar: Any) -> list[Any]:
        ray = self._ray
        remote = ray.remote(_call)
        refs = [remote.remote(fn, job) for job in jobs]
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            if bar is not None:
                bar.update(len(done))
        return ray.get(refs)

    def close(self) -> None:
        """Stop the worker processes; shut Ray down if this pool started it."""
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        if self._ray is not None and self._ray_owned:
            self._ray.shutdown()
            self._ray_owned = False

    def __enter__(self) -> JobPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _call(fn: Callable[..., Any], job: dict[str, Any]) -> Any:
    return fn(**job)
