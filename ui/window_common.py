"""What the main window's parts share: page numbers, timings, the shot on screen."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

log = logging.getLogger("bctscan_ui.main")

# The main window's mixins (menus, study access, pages) are parts of one QMainWindow: the type
# checker sees them as one (its widget methods, ``self`` as a parent); at run time they are
# plain classes and the window itself is the QMainWindow.
if TYPE_CHECKING:
    from typing import Any

    from PySide6.QtWidgets import QMainWindow

    class WindowPart(QMainWindow):
        """The state more than one part sets (declared once, for the type checker)."""

        _t_process: float | None
        verdict: Any  # ui.verdict.Verdict of the result on screen, or None
        _lock_dialog: Any  # ui.lock.LockDialog while locked, or None
        _dialog: Any  # the tool dialog open now
        _after_save: dict[str, Any]  # what waits for Accept: landmarks, a report path
        _history_todo: list[Any]  # the visits whose numbers are still to be measured

else:
    WindowPart = object

PATIENT, CAPTURE, REVIEW, RESULT = range(4)

#: How often the rig status is refreshed while the app is idle, ms.
STATUS_INTERVAL_MS = 15000
#: How often the positioning preview is refreshed, ms.
PREVIEW_INTERVAL_MS = 500


#: The window's default size: fits a 1366x768 laptop screen with a task bar and a title bar.
DEFAULT_SIZE = (1280, 700)


def default_size(screen=None):
    """:data:`DEFAULT_SIZE`, or less where the screen's free area is smaller."""
    from PySide6.QtCore import QSize

    w, h = DEFAULT_SIZE
    if screen is not None:
        free = screen.availableGeometry()
        w, h = min(w, free.width() - 16), min(h, free.height() - 48)  # leave room for the frame
    return QSize(max(640, w), max(480, h))


def remove_working_capture(path, captures_dir) -> bool:
    """Delete a capture folder from the working folder (never anything outside it).

    The study's archive keeps its own copy of every saved capture; the working copy is only
    needed while the scan is on screen. Returns True when something was deleted.
    """
    import shutil

    if not path or not captures_dir:
        return False
    p, root = Path(path).resolve(), Path(captures_dir).resolve()
    if p == root or root not in p.parents or not p.is_dir():
        return False
    shutil.rmtree(p, ignore_errors=True)
    log.info("working capture %s deleted", p.name)
    return not p.exists()


@dataclass
class Shot:
    """A capture on disk plus what the checks found."""

    folder: object  # bctscan.rig.CaptureFolder
    left: np.ndarray
    right: np.ndarray
    qa: object  # bctscan.recon.CaptureQA
    skew_s: float
    thumbs: tuple | None = None
