"""Offline reprocessing of a study's captures: local process pool or Dask distributed."""

from bctscan.batch._jobs import (
    Job,
    JobResult,
    check_capture_surface,
    find_jobs,
    read_result,
    result_key,
    run_job,
)
from bctscan.batch._run import run_dask, run_local

__all__ = [
    "Job",
    "JobResult",
    "check_capture_surface",
    "find_jobs",
    "read_result",
    "result_key",
    "run_dask",
    "run_job",
    "run_local",
]
