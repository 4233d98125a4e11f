"""Run many jobs: a local process pool, or a Dask cluster for a study-sized reprocessing."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed

from bctscan.batch._jobs import Job, JobResult, run_job


def run_local(
    jobs: Iterable[Job],
    out_root: str,
    workers: int = 1,
    on_result: Callable[[JobResult], None] | None = None,
) -> list[JobResult]:
    """Run jobs in ``workers`` processes (1 = in this process); results in input order.

    Parameters
    ----------
    jobs : iterable of Job
        The jobs.
    out_root : str
        The output root (see :func:`~bctscan.batch.run_job`).
    workers : int, default 1
        Worker processes; 1 or less runs the jobs here, one after the other.
    on_result : callable, optional
        Called with each :class:`~bctscan.batch.JobResult` as it finishes (completion order).

    Returns
    -------
    list of JobResult
        One per job, in the order of ``jobs``.
    """
    jobs = list(jobs)
    if workers <= 1:
        results = []
        for job in jobs:
            res = run_job(job, out_root)
            if on_result:
                on_result(res)
            results.append(res)
        return results
    by_name: dict[int, JobResult] = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_job, job, out_root): i for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            res = fut.result()
            by_name[futures[fut]] = res
            if on_result:
                on_result(res)
    return [by_name[i] for i in range(len(jobs))]


def run_dask(
    jobs: Iterable[Job],
    out_root: str,
    scheduler: str | None = None,
    workers: int = 2,
    on_result: Callable[[JobResult], None] | None = None,
) -> list[JobResult]:
    """Run jobs on a Dask cluster.

    Parameters
    ----------
    jobs : iterable of Job
        The jobs.
    out_root : str
        The output root, as the workers see it (see :func:`~bctscan.batch.run_job`).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``); if None a LocalCluster with
        ``workers`` single-threaded worker processes is started and torn down here.
    workers : int, default 2
        Worker processes of the local cluster (unused with ``scheduler``).
    on_result : callable, optional
        Called with each :class:`~bctscan.batch.JobResult` as it finishes (completion order).

    Returns
    -------
    list of JobResult
        One per job, in the order of ``jobs``.

    Raises
    ------
    MissingExtraError
        If Dask (``bctscan[dask]``) is not installed.
    """
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        from bctscan.errors import MissingExtraError

        raise MissingExtraError("dask", "running a batch on a Dask cluster (--dask)") from None

    jobs = list(jobs)
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
    client = Client(scheduler or cluster)
    try:
        futures = [client.submit(run_job, job, out_root, pure=False) for job in jobs]
        index = {f.key: i for i, f in enumerate(futures)}
        results: dict[int, JobResult] = {}
        for fut in dask_completed(futures):
            res = fut.result()
            results[index[fut.key]] = res
            if on_result:
                on_result(res)
        return [results[i] for i in range(len(jobs))]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
