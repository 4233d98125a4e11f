"""Heavy library calls in a separate process, so the GUI's event loop never waits for them.

Numpy, SciPy and OpenCV release the GIL for most of their kernels, but not all of them (KD-tree
builds, some reductions, pure-Python loops): in a thread of the GUI process such a call can
hold the event loop for seconds. The app therefore runs the pipeline and the comparisons in
one persistent child process (``spawn`` start method: safe with Qt's threads), started in the
background after start-up. A :class:`ui.workers.Job` drives it from a QThread: it sends the
call, relays ``progress(stage, fraction)`` messages as Qt signals, forwards Cancel (a shared
event the library checks between stages) and returns the result or re-raises the error.

Targets are named ``"module:function"`` and must be Qt-free; they are called as
``fn(*args, progress=..., cancel=..., **kwargs)``.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import multiprocessing as mp
import threading
import traceback
from typing import Any

log = logging.getLogger("bctscan_ui.procworker")

#: How often the driving thread looks at the Cancel flag while waiting, s.
POLL_S = 0.05


class RemoteError(Exception):
    """An exception from the child that could not be sent back as itself."""


class _Progress:
    def __init__(self, conn) -> None:
        self.conn = conn

    def __call__(self, stage, fraction) -> None:
        self.conn.send(("progress", str(stage), float(fraction)))


def _serve(conn, cancel) -> None:  # runs in the child
    logging.basicConfig(level=logging.WARNING)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        target, args, kwargs = msg
        try:
            mod, _, name = target.partition(":")
            fn = getattr(importlib.import_module(mod), name)
            result = fn(*args, progress=_Progress(conn), cancel=cancel, **kwargs)
            conn.send(("done", result))
        except BaseException as exc:  # noqa: BLE001  sent back to the GUI, which shows it in plain words
            tb = traceback.format_exc()
            try:
                conn.send(("error", exc, tb))
            except Exception:  # noqa: BLE001  an error that cannot be pickled goes back as text
                conn.send(("error", RemoteError(f"{type(exc).__name__}: {exc}"), tb))


def _warm(progress=None, cancel=None, modules=()) -> bool:  # runs in the child
    for m in modules:
        importlib.import_module(m)
    return True


class WorkerProcess:
    """One child process serving calls one at a time (thread-safe)."""

    def __init__(self) -> None:
        self._ctx = mp.get_context("spawn")
        self._lock = threading.Lock()
        self._state = threading.Lock()  # guards _proc/_conn against stop() during a start
        # the child, its pipe and its Cancel flag (None until started, and after stop())
        self._proc: Any = None
        self._conn: Any = None
        self._cancel: Any = None
        self._stopped = False

    def _ensure(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            return
        from bctscan.errors import Cancelled

        parent, child = self._ctx.Pipe()
        cancel = self._ctx.Event()
        proc = self._ctx.Process(
            target=_serve, args=(child, cancel), daemon=True, name="bctscan-worker"
        )
        proc.start()
        child.close()
        with self._state:
            if self._stopped:  # the app closed while the helper was starting
                proc.terminate()
                proc.join(3)
                parent.close()
                raise Cancelled("the app is closing")
            self._proc, self._conn, self._cancel = proc, parent, cancel

    def call(self, target: str, *args, progress=None, cancel=None, **kwargs):
        """Run ``target`` in the child; blocks the calling (worker) thread, never the GUI."""
        from bctscan.errors import Cancelled

        with self._lock:
            self._ensure()
            self._cancel.clear()
            self._conn.send((target, args, kwargs))
            while True:
                if cancel is not None and cancel.is_set():
                    self._cancel.set()
                conn, proc = self._conn, self._proc
                if conn is None or proc is None:
                    raise Cancelled("the app is closing")
                try:
                    if not conn.poll(POLL_S):
                        if not proc.is_alive():
                            self._proc = None
                            raise RemoteError(
                                "the processing helper stopped unexpectedly; try again"
                            )
                        continue
                    msg = conn.recv()
                except (EOFError, OSError):
                    self._proc = None
                    if cancel is not None and cancel.is_set():
                        raise Cancelled("cancelled") from None
                    raise RemoteError(
                        "the processing helper stopped unexpectedly; try again"
                    ) from None
                kind = msg[0]
                if kind == "progress":
                    if progress is not None:
                        progress(msg[1], msg[2])
                elif kind == "done":
                    if cancel is not None and cancel.is_set():
                        raise Cancelled("cancelled")
                    return msg[1]
                else:
                    exc, tb = msg[1], msg[2]
                    if isinstance(exc, Cancelled):  # the nurse pressed Cancel: not an error
                        log.info("%s cancelled in the worker process", target)
                    else:
                        log.error("%s failed in the worker process:\n%s", target, tb)
                    raise exc

    def warm(self, modules) -> None:
        self.call("bctscan_ui.procworker:_warm", modules=tuple(modules))

    def stop(self) -> None:
        """End the child (at exit). A call in progress is cancelled first."""
        with self._state:
            self._stopped = True
            if self._cancel is not None:
                self._cancel.set()
            proc, conn = self._proc, self._conn
            self._proc = self._conn = None
        if proc is None or conn is None:
            return
        with contextlib.suppress(OSError, ValueError):
            conn.send(None)
        proc.join(2)
        if proc.is_alive():
            proc.terminate()
            proc.join(3)
        with contextlib.suppress(OSError):
            conn.close()


_SHARED: WorkerProcess | None = None
_MEASURING: WorkerProcess | None = None


def shared() -> WorkerProcess:
    """The helper process of the capture flow (reconstruction, comparisons), started on first
    use."""
    global _SHARED  # noqa: PLW0603  the app's one helper process, started on first use
    if _SHARED is None:
        _SHARED = WorkerProcess()
    return _SHARED


def measuring() -> WorkerProcess:
    """The helper process of the stored visits' measures (tens of seconds each): a second one,
    so that a capture's processing never queues behind them."""
    global _MEASURING  # noqa: PLW0603  the visit history's helper, started on first use
    if _MEASURING is None:
        _MEASURING = WorkerProcess()
    return _MEASURING


def stop_shared() -> None:
    """End both helper processes (the app is closing)."""
    global _SHARED, _MEASURING  # noqa: PLW0603  the app's helper processes
    for proc in (_SHARED, _MEASURING):
        if proc is not None:
            proc.stop()
    _SHARED = _MEASURING = None
