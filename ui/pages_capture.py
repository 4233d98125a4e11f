"""The capture page's part of the flow: the cameras' settings, the preview, the exposure check
and the capture itself, up to the picture checks on the review page.

Part of :class:`ui.main_window.MainWindow` through :class:`ui.pages.PagesMixin`.
"""

from __future__ import annotations

import datetime as _dt
import logging
import uuid
from pathlib import Path

from PySide6.QtCore import QTimer

from .rig_checks import app_slide, projector_gamma, settings_words, with_rig_checks
from .session import POSITIONING
from .window_common import CAPTURE, Shot, WindowPart, remove_working_capture

log = logging.getLogger("bctscan_ui.main")


class CapturePagesMixin(WindowPart):
    """Positioning, exposure check and capture."""

    def configure_cameras(self) -> None:
        """At the start of a visit's positioning: set every camera that takes remote settings to
        the rig profile's and read them back (as the capture does again); what a camera did not
        take is said on the positioning screen."""
        rig = self.handle.rig if self.handle is not None else None
        cams = [getattr(rig, r, None) for r in ("left", "right", "side")] if rig is not None else []
        key = (self.session.patient_id, getattr(self.visit, "id", None))
        if not any(callable(getattr(c, "configure", None)) for c in cams if c is not None):
            return
        if "settings" in self.jobs or getattr(self, "_configured_for", None) == key:
            return
        page = self.capture_page

        def work(progress, cancel):
            from bctscan.rig._capture import configure_rig

            return configure_rig(rig)

        def done(out):
            self._configured_for = key
            ok, text, fix = settings_words(*out)
            page.set_settings_note(text + (f" {fix}" if fix else ""), "ok" if ok else "warn")
            self._update_capture_enabled()

        def failed(exc):
            page.set_settings_note(f"The camera settings could not be set: {exc}", "bad")
            self._update_capture_enabled()

        page.set_settings_note("Setting the cameras from the rig profile…", "")
        self._run("settings", work, done=done, failed=failed)
        self._update_capture_enabled()

    def go_capture(self) -> None:
        self.result_view.clear()
        self.configure_cameras()
        outcome = getattr(self, "exposure_outcome", None)
        if outcome is not None and outcome[0] != self.session.patient_id:
            self.exposure_outcome = None  # another patient: their own check
            self.capture_page.exposure.reset()
        self.capture_page.title.setText(
            f"Position the patient ({self.patient.study_id})"
            if self.patient
            else "Position the patient"
        )
        self._render()
        self.capture_page.capture_button.setFocus()
        self.preview_timer.start()
        self.refresh_preview()
        if self.prewarmed:  # build the 3D view while the nurse positions the patient
            QTimer.singleShot(100, self.result_view.prepare)
        self.stage_changed.emit("capture")

    def refresh_preview(self) -> None:
        if self.stack.currentIndex() != CAPTURE or any(
            k in self.jobs for k in ("preview", "capture", "exposure")
        ):
            return
        rig = self.handle.rig if self.handle else None
        cam = getattr(rig, "left", None)
        if cam is None:
            self.capture_page.preview.set_image(
                None, "No preview: the left camera is not available."
            )
            return

        def work(progress, cancel):
            return cam.preview()

        def show(img):
            if img is None:
                virtual = self.handle is not None and self.handle.kind == "virtual"
                self.capture_page.preview.set_image(
                    None,
                    "The virtual rig gives no live preview: the mannequin stands on its mark."
                    if virtual
                    else "This camera gives no live preview: check the position through "
                    "the viewfinder, using the guide lines on the floor.",
                )
                self.preview_timer.stop()
            else:
                self.capture_page.preview.set_image(img, "")

        self._run(
            "preview",
            work,
            done=show,
            failed=lambda exc: log.warning("preview failed: %s", exc),
            quiet=True,
        )

    # ------------------------------------------------------------------ exposure check
    def exposure_blocker(self) -> str:
        """Why the exposure check cannot run now ('' when it can)."""
        rig = self.handle.rig if self.handle is not None else None
        if rig is None or rig.left is None or rig.right is None:
            return "no rig with both cameras"
        if self.session.state != POSITIONING:
            return "not on the positioning screen"
        if any(k in self.jobs for k in ("capture", "exposure", "exposure-apply", "settings")):
            return "busy"
        return ""

    def _update_exposure_enabled(self) -> None:
        panel = self.capture_page.exposure
        if "exposure" not in self.jobs:
            panel.check_button.setEnabled(not self.exposure_blocker())

    def exposure_check(self) -> None:
        """Run the exposure assistant with the slide on the patient (test pairs, a proposal)."""
        if self.exposure_blocker():
            return
        from .exposure_check import run_check

        self.preview_timer.stop()
        panel = self.capture_page.exposure
        panel.set_running(True)
        rig, projector, patient = self.handle.rig, self.projector, self.session.patient_id
        gamma, profile_path = projector_gamma(self.handle), self.settings.rig_profile

        def work(progress, cancel):
            try:
                return run_check(
                    rig,
                    gamma=gamma,
                    patient=patient,
                    profile_path=profile_path,
                    progress=progress,
                    cancel=cancel,
                )
            finally:
                projector.hide()

        def done(outcome):
            self.exposure_outcome = (patient, outcome)
            log.info("exposure check: %s", outcome.result.as_dict()["exposures"])
            panel.show_outcome(outcome)
            self._exposure_over()

        def failed(exc):
            panel.set_running(False)
            panel.set_progress("")
            self._exposure_over()
            self.fail(exc, "The exposure check could not finish")

        def cancelled():
            panel.set_running(False)
            panel.set_progress(
                "Exposure check cancelled: the cameras keep the settings of the last test pair."
            )
            self._exposure_over()

        self._run(
            "exposure",
            work,
            done=done,
            failed=failed,
            cancelled=cancelled,
            progress=lambda text, fraction: panel.set_progress(text),
        )
        self._update_capture_enabled()

    def _exposure_over(self) -> None:
        self._update_capture_enabled()
        if self.stack.currentIndex() == CAPTURE:
            self.preview_timer.start()
        self.refresh_status()

    def cancel_exposure_check(self) -> None:
        job = self.jobs.get("exposure")
        if job is not None:
            job.cancel()
            self.capture_page.exposure.set_progress("Cancelling after this test pair…")

    def apply_exposure(self) -> None:
        """Keep the check's result: cameras, the slide white level in the profile, the patient."""
        kept = getattr(self, "exposure_outcome", None)
        if kept is None or "exposure-apply" in self.jobs or self.exposure_blocker():
            return
        patient, outcome = kept
        if patient != self.session.patient_id:
            return
        from .exposure_check import apply_check

        rig, profile_path = self.handle.rig, self.settings.rig_profile
        panel = self.capture_page.exposure
        panel.apply_button.setEnabled(False)

        def work(progress, cancel):
            return apply_check(rig, outcome, patient=patient, profile_path=profile_path)

        def done(words):
            panel.show_applied(words)
            self._update_capture_enabled()

        def failed(exc):
            panel.apply_button.setEnabled(True)
            self._update_capture_enabled()
            self.fail(exc, "The exposure settings could not be applied")

        self._run("exposure-apply", work, done=done, failed=failed)
        self._update_capture_enabled()

    def capture(self) -> None:
        if (
            "capture" in self.jobs
            or "exposure" in self.jobs
            or "exposure-apply" in self.jobs
            or "settings" in self.jobs
            or self.capture_blocker()
            or not self.session.can_capture
            or not self.logged_in
        ):
            return
        self.preview_timer.stop()
        self.capture_page.set_busy(True)
        rig = self.handle.rig
        dest = Path(self.settings.captures_dir) / (
            _dt.datetime.now().strftime("%Y%m%d-%H%M%S-") + uuid.uuid4().hex[:8]
        )
        calib_id = self.calibration.id if self.calibration is not None else None
        visit_id = getattr(self.visit, "id", None)
        projector = self.projector
        gamma = projector_gamma(self.handle)

        def work(progress, cancel):
            from bctscan.rig._capture import capture_to_folder

            from .procworker import shared

            progress("shoot", 0.0)
            try:
                # the library's capture, as `bctscan capture`: settings set and read back,
                # both cameras released together, the timing checked, partial pictures kept
                result = capture_to_folder(
                    rig,
                    dest,
                    slide=app_slide(rig.profile, gamma),
                    meta={"calibration_id": calib_id, "visit_id": visit_id, "app": "bctscan-gui"},
                )
            finally:
                projector.hide()
            folder = result.folder
            left, right = folder.read("left"), folder.read("right")
            progress("check", 0.8)
            qa = shared().call(
                "bctscan.recon:run_capture_checks", left, right, result.timing.skew_s
            )
            qa = with_rig_checks(qa, result)
            from .capture import thumbnail

            out = Shot(folder, left, right, qa, result.timing.skew_s)
            out.thumbs = (thumbnail(left), thumbnail(right))  # scaled here, not on the GUI thread
            out.rig_result = result
            return out

        taken_for = (self.session.patient_id, visit_id)
        self._run(
            "capture",
            work,
            done=lambda shot: self._captured(shot, taken_for),
            failed=self._capture_failed,
        )

    def _capture_failed(self, exc) -> None:
        self.capture_page.set_busy(False)
        self._update_capture_enabled()
        self.fail(exc, "The picture could not be taken")
        self.refresh_status()

    def _captured(self, shot: Shot, taken_for=None) -> None:
        self.capture_page.set_busy(False)
        now = (self.session.patient_id, getattr(self.visit, "id", None))
        if self.session.state != POSITIONING or (taken_for is not None and taken_for != now):
            # the nurse left the capture screen meanwhile (maybe for another patient): these
            # pictures belong to nobody on screen now
            log.info("pictures taken for %s dropped: the session moved on", taken_for)
            remove_working_capture(shot.folder.path, self.settings.captures_dir)
            self._update_capture_enabled()
            return
        self.review_page.reset()
        self.review_page.lay_out_stages(self._has_previous_visit())
        self.session.captured(shot)
        log.info("captured %s; QA %s", shot.folder.path, shot.qa.as_dict()["checks"])
        self.review_page.set_images(*getattr(shot, "thumbs", (shot.left, shot.right)))
        self.review_page.set_qa(shot.qa)
        row = self.review_page.qa_rows.get("settings")
        if row is not None and not shot.qa.measures.get("settings_ok", True):
            c = next(c for c in shot.qa.checks if c.key == "settings")
            row.setText(f"<b>!</b> {c.text}<br><i>{c.fix}</i>")
            row.setProperty("level", "warn")
        self.session.checked()
        self.stage_changed.emit("review")
        if shot.qa.ok:
            QTimer.singleShot(50, self.process)  # after the review page is on screen
