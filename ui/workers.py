"""Long work off the GUI thread: a QThread worker with progress, result, error and Cancel.

The library reports progress through a plain callback ``progress(stage, fraction)`` and checks
``cancel.is_set()`` between stages (raising :class:`bctscan.errors.Cancelled`); this module
bridges both to Qt signals, so the GUI thread only ever receives queued signals and never waits.

Example
-------
>>> job = Job(lambda progress, cancel: reconstruct(l, r, c, progress=progress, cancel=cancel))
>>> job.progress.connect(bar.update); job.done.connect(show); job.start()
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QObject, QThread, Signal, Slot

log = logging.getLogger("bctscan_ui.workers")

_LIVE: set[Job] = set()  # jobs keep themselves alive until their thread has finished


class _Runner(QObject):
    progress = Signal(str, float)
    done = Signal(object)
    failed = Signal(object)
    cancelled = Signal()

    def __init__(
        self, fn: Callable[..., Any], cancel: threading.Event, name: str, quiet: bool = False
    ) -> None:
        super().__init__()
        self.fn = fn
        self.cancel = cancel
        self.name = name
        self.level = logging.DEBUG if quiet else logging.INFO

    def _progress(self, stage: str, fraction: float) -> None:
        self.progress.emit(str(stage), float(fraction))

    @Slot()
    def run(self) -> None:
        from bctscan.errors import Cancelled

        t0 = time.perf_counter()
        try:
            result = self.fn(self._progress, self.cancel)
        except Cancelled:
            log.log(self.level, "%s cancelled after %.2f s", self.name, time.perf_counter() - t0)
            self.cancelled.emit()
        except BaseException as exc:  # noqa: BLE001  reported to the user by the receiver
            if self.cancel.is_set():
                self.cancelled.emit()
            else:
                self.failed.emit(exc)
        else:
            log.log(self.level, "%s finished in %.2f s", self.name, time.perf_counter() - t0)
            if self.cancel.is_set():
                self.cancelled.emit()
            else:
                self.done.emit(result)
        finally:
            QThread.currentThread().quit()  # the thread ends by itself, even if the GUI is closing


class Job(QObject):
    """Run ``fn(progress, cancel)`` in its own QThread.

    Signals
    -------
    progress(stage: str, fraction: float)
    done(result)
    failed(exception)
    cancelled()
    finished()
        After exactly one of done/failed/cancelled, once the thread has stopped.
    """

    progress = Signal(str, float)
    done = Signal(object)
    failed = Signal(object)
    cancelled = Signal()
    finished = Signal()

    def __init__(
        self,
        fn: Callable[..., Any],
        name: str = "job",
        parent: QObject | None = None,
        quiet: bool = False,
    ) -> None:
        super().__init__(parent)
        self.name = name
        self.cancel_event = threading.Event()
        self._thread = QThread()
        self._thread.setObjectName(name)
        self._runner = _Runner(fn, self.cancel_event, name, quiet)
        self._runner.moveToThread(self._thread)
        self._thread.started.connect(self._runner.run)
        self._runner.progress.connect(self.progress)
        self._runner.done.connect(self._on_done)
        self._runner.failed.connect(self._on_failed)
        self._runner.cancelled.connect(self._on_cancelled)
        self._thread.finished.connect(self._on_thread_finished)
        self._active = False
        self.outcome: str | None = None
        self.result: Any = None
        self.error: BaseException | None = None

    def start(self) -> Job:
        _LIVE.add(self)
        self._active = True
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Ask the work to stop at its next check (the library raises Cancelled)."""
        self.cancel_event.set()

    def is_running(self) -> bool:
        """True from :meth:`start` until just before ``done``/``failed``/``cancelled`` is emitted
        (so a slot of those signals may start the next job)."""
        return self._active

    def wait(self, ms: int = 30000) -> bool:
        return self._thread.wait(ms) if self._thread.isRunning() else True

    def _on_done(self, result) -> None:
        self.outcome, self.result = "done", result

    def _on_failed(self, exc) -> None:
        self.outcome, self.error = "failed", exc

    def _on_cancelled(self) -> None:
        self.outcome = "cancelled"

    def _on_thread_finished(self) -> None:
        self._thread.wait()  # the thread has left run(); make sure it has fully stopped
        self._active = False
        if self.outcome == "done":
            self.done.emit(self.result)
        elif self.outcome == "failed":
            self.failed.emit(self.error)
        elif self.outcome == "cancelled":
            self.cancelled.emit()
        self.finished.emit()
        _LIVE.discard(self)


def cancel_all(wait_ms: int = 10000) -> None:
    """Cancel every running job and wait for the threads (used when the app closes)."""
    for job in list(_LIVE):
        job.cancel()
    for job in list(_LIVE):
        job.wait(wait_ms)
