"""The result page's part of the flow: the surface on screen, landmarks and report asked for
before the scan is stored, Accept (or "Save anyway") and what follows the save.

Part of :class:`ui.main_window.MainWindow` through :class:`ui.pages.PagesMixin`.
"""

from __future__ import annotations

import logging
import time

from .session import CLEARED, SAVED, SessionError
from .session import RESULT as RESULT_STATE
from .verdict import judge
from .window_common import WindowPart, remove_working_capture

log = logging.getLogger("bctscan_ui.main")


class ResultPagesMixin(WindowPart):
    """The live result: verdict, Accept and save."""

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
            # landmarks placed before Accept are stored in the same transaction
            return study.save_result(
                patient,
                visit,
                shot.folder,
                shot.qa.as_dict(),
                recon,
                calib_path,
                metrics=metrics,
                landmarks=landmarks,
            )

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
