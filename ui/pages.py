"""The main window's pages: patient -> capture -> check -> process -> result -> accept.

The capture session (:class:`ui.session.Session`) holds the state; these handlers start the
work for each step and the window shows the page of the session's state.
Part of :class:`ui.main_window.MainWindow` (a mixin over its widgets and settings), made of one
mixin per page: :mod:`ui.pages_patient` (and the visit history, :mod:`ui.pages_history`),
:mod:`ui.pages_capture`, :mod:`ui.pages_review`, :mod:`ui.pages_result`.
"""

from __future__ import annotations

from .pages_capture import CapturePagesMixin
from .pages_history import HistoryPagesMixin
from .pages_patient import PatientPagesMixin
from .pages_result import ResultPagesMixin
from .pages_review import ReviewPagesMixin
from .rig_checks import app_slide, projector_gamma, settings_words, with_rig_checks

__all__ = [
    "PagesMixin",
    "app_slide",
    "projector_gamma",
    "settings_words",
    "with_rig_checks",
]


class PagesMixin(
    PatientPagesMixin, HistoryPagesMixin, CapturePagesMixin, ReviewPagesMixin, ResultPagesMixin
):
    """The nurse's flow through the pages, driven by the capture session."""
