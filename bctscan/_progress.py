"""The one progress and cancel protocol of long library calls.

A long call (reconstruction, calibration, comparison, validation) takes ``progress`` and
``cancel`` keyword arguments:

- ``progress(stage, fraction)``: ``stage`` is a short stage name (``"gabor"``, ``"assess"``),
  ``fraction`` in [0, 1] within that stage; the return value is ignored. The CLI draws a bar,
  the app forwards it to a Qt signal from its worker.
- ``cancel``: anything with ``is_set() -> bool`` (a :class:`threading.Event`, or the app's
  worker token); the call checks it between steps and raises :class:`bctscan.errors.Cancelled`.
"""

from __future__ import annotations

from typing import Protocol

from bctscan.errors import Cancelled


class Progress(Protocol):
    """``progress(stage, fraction)``: a stage name and how far it is, fraction in [0, 1]."""

    def __call__(self, stage: str, fraction: float, /) -> object: ...


class CancelToken(Protocol):
    """Asked between steps whether the caller wants the work stopped."""

    def is_set(self) -> bool:
        """Whether the work should stop.

        Returns
        -------
        bool
            True once the caller has asked for a stop.
        """
        ...


def check_cancel(cancel: CancelToken | None, what: str) -> None:
    """Raise :class:`~bctscan.errors.Cancelled` if ``cancel`` is set.

    Parameters
    ----------
    cancel : CancelToken or None
        None never cancels.
    what : str
        What was stopped, for the message (e.g. ``"comparison"``).

    Raises
    ------
    Cancelled
        ``"<what> cancelled"``.
    """
    if cancel is not None and cancel.is_set():
        raise Cancelled(f"{what} cancelled")
