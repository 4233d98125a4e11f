"""The review page's part of the flow: processing the checked pictures (or retaking them).

Part of :class:`ui.main_window.MainWindow` through :class:`ui.pages.PagesMixin`.
"""

from __future__ import annotations

import logging
import time

from .session import CAPTURED, PROCESSING
from .session import QA as QA_STATE
from .session import RESULT as RESULT_STATE
from .window_common import WindowPart

log = logging.getLogger("bctscan_ui.main")


class ReviewPagesMixin(WindowPart):
    """Retake, process, cancel."""

    def retake(self) -> None:
        if "accept" in self.jobs or self.session.state not in (
            CAPTURED,
            QA_STATE,
            PROCESSING,
            RESULT_STATE,
        ):
            return
        if "process" in self.jobs:
            self.cancel_processing()
        self._discard_scan()
        self.session.retake()
        self.go_capture()

    def process(self) -> None:
        if self.session.state != QA_STATE or "process" in self.jobs:
            return
        if self.calibration is None:
            self.fail(RuntimeError("no calibration"), "No calibration")
            return
        scan = self.session.processing()
        shot, calib = scan.shot, self.calibration
        patient, visit = self.patient, self.visit
        study = self._study

        def work(progress, cancel):
            from .procworker import shared

            prev = self._previous_surface(study, patient, visit)  # store reads, off the GUI thread
            # surface, then the comparisons (last visit, reference/truth, contour error), all in
            # the worker process; the 3D view is only put in the window once they are done
            return shared().call(
                "bctscan_ui.processing:process_shot",
                shot.left,
                shot.right,
                calib,
                progress=progress,
                cancel=cancel,
                previous=prev,
                side_path=shot.folder.side_path,
                capture_dir=shot.folder.path,
            )

        self.review_page.set_processing(True, with_previous=self._has_previous_visit())
        self.stage_changed.emit("processing")
        self._t_process = time.perf_counter()
        self._run(
            "process",
            work,
            done=lambda out: self._processed(scan, out),
            failed=self._process_failed,
            cancelled=self._process_cancelled,
            progress=self.review_page.stages.update_stage,
        )

    def _has_previous_visit(self) -> bool:
        """True when an earlier visit of this patient exists (the comparison is a stage then)."""
        visits = getattr(self.patient_panel, "visits", []) or []
        return any(
            getattr(v, "captures", 0) and getattr(v, "id", None) != getattr(self.visit, "id", None)
            for v in visits
        )

    def cancel_processing(self) -> None:
        job = self.jobs.get("process")
        if job is not None:
            job.cancel()
            self.review_page.set_message("Cancelling…")

    def _process_cancelled(self) -> None:
        if self.session.state == PROCESSING:
            self.session.processing_stopped()
        self.review_page.set_processing(False)
        self.review_page.set_cancelled()
        self._update_title()
        self.stage_changed.emit("cancelled")

    def _process_failed(self, exc) -> None:
        if self.session.state == PROCESSING:
            self.session.processing_stopped()
        self.review_page.set_processing(False)
        self.review_page.set_message("The surface could not be computed. Please retake.")
        self.review_page.title.setText("Please retake: the surface could not be computed.")
        self._update_title()
        self.fail(exc, "Processing failed")
        self.stage_changed.emit("failed")

    def _previous_surface(self, study, patient, visit):
        """(vertices, faces, label) of this patient's latest earlier accepted surface, or None."""
        if study is None or patient is None or visit is None:
            return None
        try:
            return study.previous_surface(patient, visit)
        except Exception:
            log.exception("previous surface lookup failed")
            return None
