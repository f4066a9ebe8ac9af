"""JobPool: where the jobs run must not change what the experiment reports."""

from __future__ import annotations

import pytest

from tests.experiments import _jobs
from wamctl.errors import ConfigurationError
from wamctl.experiments.pool import JobPool, default_workers


def _jobs_list(n: int = 6) -> list[dict]:
    # the first job sleeps longest: the processes finish out of order
    return [{"seed": 100 + i, "index": i, "delay": 0.05 * (n - i)} for i in range(n)]


def test_processes_give_the_serial_results_in_job_order():
    jobs = _jobs_list()
    with JobPool(1, progress=False) as serial:
        assert serial.kind == "serial"
        a = serial.map(_jobs.seeded, jobs)
    with JobPool(2, progress=False) as procs:
        assert procs.kind == "processes"
        b = procs.map(_jobs.seeded, jobs)
    assert [r["index"] for r in a] == list(range(len(jobs)))
    assert a == b


def test_a_pool_is_reused_across_maps():
    with JobPool(2, progress=False) as pool:
        first = pool.map(_jobs.seeded, _jobs_list(3))
        second = pool.map(_jobs.seeded, _jobs_list(3))
    assert first == second


@pytest.mark.parametrize("workers", [1, 2])
def test_the_first_failing_job_in_job_order_propagates(workers):
    jobs = [{"index": i, "bad": (2, 4)} for i in range(6)]
    with JobPool(workers, progress=False) as pool, pytest.raises(ValueError, match="job 2"):
        pool.map(_jobs.fails_at, jobs)


@pytest.mark.parametrize("workers", [0, -3])
def test_bad_worker_counts_are_refused(workers):
    with pytest.raises(ConfigurationError, match="at least 1"):
        JobPool(workers)


def test_default_workers_is_the_usable_cpu_count():
    assert 1 <= default_workers()
    assert JobPool(progress=False).workers == default_workers()


def test_an_empty_job_list_gives_no_results():
    with JobPool(2, progress=False) as pool:
        assert pool.map(_jobs.seeded, []) == []


def test_ray_on_a_local_instance_gives_the_serial_results():
    ray = pytest.importorskip("ray", reason="Ray is not installed (extra 'cluster')")
    jobs = _jobs_list(4)
    with JobPool(1, progress=False) as serial:
        a = serial.map(_jobs.seeded, jobs)
    try:
        with JobPool(2, ray_address="local", progress=False) as pool:
            assert pool.kind == "ray"
            b = pool.map(_jobs.seeded, jobs)
            with pytest.raises(ValueError, match="job 1"):
                pool.map(_jobs.fails_at, [{"index": i, "bad": (1,)} for i in range(3)])
    finally:
        if ray.is_initialized():
            ray.shutdown()
    assert a == b
