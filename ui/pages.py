"""The main window's pages: patient -> capture -> check -> process -> result -> accept.

The capture session (:class:`ui.session.Session`) holds the state; these handlers start the
work for each step and the window shows the page of the session's state.
Part of :class:`ui.main_window.MainWindow` (a mixin over its widgets and settings).
"""

from __future__ import annotations

import datetime as _dt
import logging
import time
import uuid
from pathlib import Path

from PySide6.QtCore import QTimer

from bctscan_ui.session import (
    CAPTURED,
    CLEARED,
    POSITIONING,
    PROCESSING,
    SAVED,
    VISIT,
    Session,
    SessionError,
)
from bctscan_ui.session import PATIENT as PATIENT_STATE
from bctscan_ui.session import QA as QA_STATE
from bctscan_ui.session import RESULT as RESULT_STATE
from bctscan_ui.verdict import judge
from bctscan_ui.window_common import (
    CAPTURE,
    PATIENT,
    RESULT,
    REVIEW,
    Shot,
    remove_working_capture,
)

log = logging.getLogger("bctscan_ui.main")


def projector_gamma(handle) -> float:
    """The tone curve of the projector the slide goes to: 1 for the virtual rig's, 2.2 for a
    video projector fed an sRGB signal (as ``bctscan exposure`` assumes)."""
    return 1.0 if getattr(handle, "kind", "") == "virtual" else 2.2


def app_slide(profile, gamma: float = 1.0):
    """The stripe slide the app projects: the profile's pattern at its white level alpha."""
    from bctscan.recon._assistant import scaled_slide
    from bctscan.rig import render_slide

    return scaled_slide(
        render_slide(profile.pattern), profile.pattern.white_level, projector_gamma=gamma
    )


def settings_words(reports: dict, warnings: list) -> tuple[bool, str, str]:
    """(ok, text, fix) about the cameras' settings (set and read back), in the verdict's words.

    ``ok`` is False when a camera did not take a setting or the two cameras read back different
    values (a warning: the pair is still processed).
    """
    if not reports and not warnings:
        return True, "", ""
    if not warnings:
        taken = []
        for role, rep in reports.items():
            vals = [f"{r.setting} {r.value}" for r in rep.results if r.status == "set" and r.value]
            taken.append(f"{role}: {', '.join(vals) or 'kept as they were'}")
        return (
            True,
            "Both cameras took the rig profile's settings and read them back alike ("
            + "; ".join(taken)
            + ").",
            "",
        )
    return (
        False,
        "Camera settings: " + "; ".join(w.rstrip(".") for w in warnings) + ".",
        "Check the camera settings (or the rig profile) before the next patient; this pair is "
        "still processed.",
    )


def with_rig_checks(qa, result):
    """The picture checks with the rig's own: the trigger timing from the library's trigger and
    file times (against the rig profile's skew limit), and the cameras' settings."""
    from bctscan.recon._capture_qa import Check

    t = result.timing
    if t.ok:
        timing = Check("timing", True, t.message[0].upper() + t.message[1:] + ".")
    else:
        text, _, fix = t.message.partition(". ")
        timing = Check("timing", False, text[0].upper() + text[1:] + ".", fix.rstrip(".") + ".")
    checks = [timing if c.key == "timing" else c for c in qa.checks]
    if not any(c.key == "timing" for c in checks):
        checks.append(timing)
    ok, text, fix = settings_words(result.settings, result.warnings)
    if text:
        checks.append(Check("settings", True, text, fix))  # a warning, never a reason to retake
        qa.measures["settings_ok"] = ok
    qa.checks = checks
    qa.measures["skew_s"] = t.skew_s
    qa.measures["timing"] = t.as_dict()
    return qa


class PagesMixin:
    """The nurse's flow through the pages, driven by the capture session."""

    # ------------------------------------------------------------------ session
    @property
    def patient(self):
        return self.session.patient

    @property
    def visit(self):
        return self.session.visit

    @property
    def shot(self) -> Shot | None:
        return self.session.shot

    @property
    def output(self):
        return self.session.output

    @property
    def recon(self):
        return self.session.recon

    @property
    def last_saved(self):
        return self.session.last_saved

    def _render(self, session: Session | None = None) -> None:
        """Show the session: the page for its state, the header, what may be pressed."""
        s = self.session
        pages = {
            PATIENT_STATE: PATIENT,
            VISIT: PATIENT,
            CLEARED: PATIENT,
            SAVED: PATIENT,
            POSITIONING: CAPTURE,
            CAPTURED: REVIEW,
            QA_STATE: REVIEW,
            PROCESSING: REVIEW,
            RESULT_STATE: RESULT,
        }
        self.stack.setCurrentIndex(pages[s.state])
        if getattr(self, "_lock_dialog", None) is not None:
            self.who.setText("Locked")  # nothing of the patient while locked
        elif s.patient is None:
            self.who.setText("No patient chosen")
        else:
            label = f" · {s.visit.label}" if s.visit is not None else ""
            self.who.setText(f"Patient <b>{s.patient_id}</b>{label}")
        self.change_patient.setVisible(s.state not in (PATIENT_STATE, VISIT, CLEARED, SAVED))
        self._update_capture_enabled()
        self._update_title()

    def _update_title(self) -> None:
        s = self.session
        busy = " — processing…" if s.state == PROCESSING else ""
        who = f" — {s.patient_id}" if s.patient is not None else ""
        self.setWindowTitle(f"bctscan — torso scanner{who}{busy}")

    def _discard_scan(self) -> None:
        """Delete the current scan's working folder (a saved scan lives on in the archive)."""
        shot = self.session.shot
        if shot is None:
            return
        remove_working_capture(getattr(shot.folder, "path", None), self.settings.captures_dir)

    # ------------------------------------------------------------------ flow
    def change_patient_clicked(self) -> None:
        """Change patient; a result not saved yet is only dropped after asking."""
        if self.session.state != RESULT_STATE:
            self.go_patient()
            return
        from PySide6.QtWidgets import QMessageBox

        box = QMessageBox(
            QMessageBox.Icon.Question,
            "Drop this scan?",
            f"The scan of {self.session.patient_id} is not saved. Drop it and change patient?",
            parent=self,
        )
        box.setObjectName("dropScanBox")
        keep = box.addButton("Keep it", QMessageBox.ButtonRole.RejectRole)
        drop = box.addButton("Drop it and change patient", QMessageBox.ButtonRole.DestructiveRole)
        drop.setObjectName("dropScan")
        box.setDefaultButton(keep)
        box.setEscapeButton(keep)
        box.buttonClicked.connect(lambda b: self.go_patient() if b is drop else None)
        box.open()
        self._drop_box = box

    def go_patient(self) -> None:
        """Change patient: stop whatever runs, discard the scan, clear the patient."""
        if "accept" in self.jobs:
            return  # a save is running: it finishes first
        if "process" in self.jobs:
            self.cancel_processing()
        self.preview_timer.stop()
        self.projector.hide()
        self.result_view.clear()
        self._discard_scan()
        self.session.clear()
        self.patient_panel.clear("Type the patient's study ID.")
        self.stage_changed.emit("patient")

    def back_to_visits(self) -> None:
        """Back from the capture screen to this patient's visits (the patient stays)."""
        if (
            "accept" in self.jobs
            or "capture" in self.jobs
            or self.session.state not in (POSITIONING, CAPTURED, QA_STATE, RESULT_STATE)
        ):
            return
        if "process" in self.jobs:
            self.cancel_processing()
        self.preview_timer.stop()
        self.projector.hide()
        self.result_view.clear()
        self._discard_scan()
        self.session.back_to_visit()
        self.patient_panel.message.setText(
            f"Choose or add the visit for {self.session.patient_id}."
        )
        self.stage_changed.emit("patient")

    def on_found(self, patient) -> None:
        if self.session.state in (PATIENT_STATE, VISIT, CLEARED):
            self.session.choose_patient(patient)

    def on_forgotten(self) -> None:
        if self.session.state in (PATIENT_STATE, VISIT, CLEARED):
            self.session.forget_patient()

    def on_chosen(self, patient, visit) -> None:
        try:
            self.session.choose_visit(patient, visit)
        except SessionError as exc:
            log.error("visit refused: %s", exc)
            self.patient_panel.message.setText(
                "Find the patient again (press Find / create), then choose the visit."
            )
            return
        self.go_capture()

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
        from bctscan_ui.exposure_check import run_check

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
        from bctscan_ui.exposure_check import apply_check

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
            from bctscan_ui.procworker import shared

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
            from bctscan_ui.capture import thumbnail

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
            from bctscan_ui.procworker import shared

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

    def _processed(self, scan, out) -> None:
        self.stage_changed.emit("surface-ready")
        self.review_page.stages.finish()
        self.review_page.set_processing(False)
        try:
            self.session.processed(scan, out)
        except SessionError:  # a result for a scan that was retaken meanwhile
            log.info("result of an earlier scan ignored")
            return
        t0, self._t_process = self._t_process, None
        took = time.perf_counter() - t0 if t0 is not None else None  # the whole wait
        if took is not None and not out.view.summary.startswith("Ready in"):
            out.view.summary = f"Ready in {took:.0f} s. " + out.view.summary
        verdict = judge(out.recon, getattr(out.view.contour, "error", None), scan.shot.qa.failed())
        self.verdict = verdict
        who = f"{self.patient.study_id} · {self.visit.label}" if self.patient else ""
        self.result_view.set_result(out.view, f"Result {who}", verdict=verdict)
        # not stored yet: the study ID names a DICOM export; landmarks and a report wait for Accept
        self.result_view.set_context(study_id=getattr(self.patient, "study_id", None))
        self._after_save = {}
        self.stage_changed.emit("result")

    def keep_landmarks(self, doc: dict) -> None:
        """Landmarks corrected before the scan is saved: stored with the visit on Accept."""
        self._after_save = {**getattr(self, "_after_save", {}), "landmarks": doc}
        self.result_view.landmark_panel.status.setText(
            "Kept: they are saved with the visit when you accept the scan."
        )

    def report_after_save(self, path: str) -> None:
        """A visit report asked for before the scan is saved: written once it is accepted."""
        self._after_save = {**getattr(self, "_after_save", {}), "report": path}
        self.result_view.summary.setText(
            f"The visit report is written to {path} when you accept and save this scan."
        )

    def _previous_surface(self, study, patient, visit):
        """(vertices, faces, label) of this patient's latest earlier accepted surface, or None."""
        if study is None or patient is None or visit is None:
            return None
        try:
            return study.previous_surface(patient, visit)
        except Exception:
            log.exception("previous surface lookup failed")
            return None

    def accept(self) -> None:
        """Accept and save; a surface whose verdict is not good needs "Save anyway" first."""
        if (
            self.session.state != RESULT_STATE
            or "accept" in self.jobs
            or not self.result_view.ready()
        ):
            return
        if not self.result_view.good:
            self._confirm_save_anyway()
            return
        self._save()

    def _confirm_save_anyway(self) -> None:
        from PySide6.QtWidgets import QMessageBox

        box = QMessageBox(
            QMessageBox.Icon.Warning,
            "Save this surface anyway?",
            "This surface did not pass its own check. A retake is better.",
            parent=self,
        )
        box.setObjectName("saveAnywayBox")
        box.setInformativeText(self.result_view.verdict.text())
        retake = box.addButton("Retake", QMessageBox.ButtonRole.RejectRole)
        anyway = box.addButton("Save anyway", QMessageBox.ButtonRole.AcceptRole)
        anyway.setObjectName("saveAnyway")
        box.setDefaultButton(retake)
        box.setEscapeButton(retake)

        def chosen(button) -> None:
            if button is anyway:
                self._save(anyway=True)
            else:
                self.retake()

        box.buttonClicked.connect(chosen)
        box.open()
        self._confirm_box = box

    def _save(self, anyway: bool = False) -> None:
        try:
            patient, visit, scan = self.session.save_target()
        except SessionError as exc:
            log.error("save refused: %s", exc)
            self.fail(exc, "Not saved")
            return
        study = self.study()
        if study is None or study.operator is None:
            self.fail(RuntimeError("not logged in"), "Log in to save")
            return
        self.result_view.set_saving(True)
        recon = self.session.recon
        calib_path = self.settings.calibration
        metrics = dict(self.output.metrics) if self.output is not None else {}
        if self.verdict is not None:
            metrics["verdict"] = self.verdict.as_dict()  # what the nurse was told
        if anyway:
            metrics["saved_despite_verdict"] = True
        shot = scan.shot
        landmarks = getattr(self, "_after_save", {}).get("landmarks")

        def work(progress, cancel):
            saved = study.save_result(
                patient, visit, shot.folder, shot.qa.as_dict(), recon, calib_path, metrics=metrics
            )
            if landmarks is not None:
                study.save_visit_landmarks(visit, landmarks, saved.reconstruction_id)
            return saved

        self._run(
            "accept",
            work,
            done=lambda saved: self._accepted(scan, saved),
            failed=self._accept_failed,
        )

    def _write_visit_report(self, study, visit_id, path: str) -> None:
        """Write the just-saved visit's report in the background; say when it is there."""
        if study is None or visit_id is None:
            return

        def work(progress, cancel):
            from bctscan.clinic import visit_report

            visit_report(study, visit_id, path)
            return path

        def failed(exc):
            self.fail(exc, "The visit report could not be written")

        def done(written):
            log.info("visit report written: %s", written)
            if self.session.state in (CLEARED, SAVED):  # still on the "next patient" page
                self.patient_panel.message.setText(
                    self.patient_panel.message.text() + f" Visit report written: {written}"
                )

        self._run("visit-report", work, done=done, failed=failed)

    def _accept_failed(self, exc) -> None:
        self.result_view.set_saving(False)
        self.fail(exc, "The result could not be saved")

    def _accepted(self, scan, saved) -> None:
        log.info("accepted and stored: %s", saved)
        who = f"{scan.patient_id}, {getattr(self.visit, 'label', '')}"
        self.session.saved(scan, saved)
        report = getattr(self, "_after_save", {}).get("report")
        self._after_save = {}
        if report:
            adapter = self.study()
            self._write_visit_report(
                getattr(adapter, "study", None), getattr(self.visit, "id", None), report
            )
        self.result_view.clear()
        remove_working_capture(getattr(scan.shot.folder, "path", None), self.settings.captures_dir)
        self.session.clear()
        self.patient_panel.clear(f"Saved: {who}. Type the next patient's study ID.")
        self.stage_changed.emit("saved")
