"""The main window's job registry: at most one running :class:`ui.workers.Job` per kind.

A kind (``"rig"``, ``"capture"``, ``"process"``, ``"accept"``, ...) names what a job does; the
window asks ``"process" in jobs`` to know whether that work is under way, and a job leaves the
registry before its handlers run, so a handler may start the next job of the same kind.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .workers import Job


class JobRegistry(dict):
    """Running jobs by kind (a ``dict`` of kind -> :class:`~ui.workers.Job`).

    Parameters
    ----------
    parent : QObject
        Owner of the jobs (the main window).
    on_failure : callable(exc)
        Called for a failed job that has no ``failed`` handler of its own.
    """

    def __init__(self, parent: Any, on_failure: Callable[[BaseException], None]) -> None:
        super().__init__()
        self._parent = parent
        self._on_failure = on_failure

    def start(
        self,
        key: str,
        fn: Callable[..., Any],
        *,
        done: Callable[..., None] | None = None,
        failed: Callable[[BaseException], None] | None = None,
        cancelled: Callable[..., None] | None = None,
        progress: Callable[..., None] | None = None,
        quiet: bool = False,
    ) -> Job:
        """Run ``fn(progress, cancel)`` off the GUI thread as the job of kind ``key``.

        Parameters
        ----------
        key : str
            The kind; the job is ``self[key]`` until it ends.
        fn : callable(progress, cancel)
        done, failed, cancelled : callable, optional
            Handlers of the job's outcome (``failed`` defaults to the registry's
            ``on_failure``).
        progress : callable(stage, fraction), optional
            Connected to the job's progress signal.
        quiet : bool
            Do not log the job's start and end.

        Returns
        -------
        Job
            Started.
        """
        job = Job(fn, name=key, parent=self._parent, quiet=quiet)

        def forget() -> (
            None
        ):  # before the handlers run, so they may start the next job of this kind
            if self.get(key) is job:
                del self[key]

        def wrap(handler: Callable[..., None] | None) -> Callable[..., None]:
            def call(*args: Any) -> None:
                forget()
                if handler is not None:
                    handler(*args)

            return call

        job.done.connect(wrap(done))
        job.failed.connect(wrap(failed or self._on_failure))
        job.cancelled.connect(wrap(cancelled))
        if progress:
            job.progress.connect(progress)
        job.finished.connect(forget)
        self[key] = job
        job.start()
        return job
