"""The visit history's part of the flow: the patient's visits with their numbers, and an earlier
visit's stored result on the result screen (read only: Report, Export and landmark correction
work; nothing to accept).

Every read goes through the study logged in as the operator (:meth:`study_for_ui`), in
workers: the store reads in a thread, the comparison in the capture flow's helper process, the
measures in their own (:mod:`ui.history`). Part of :class:`ui.main_window.MainWindow` through
:class:`ui.pages.PagesMixin`.
"""

from __future__ import annotations

import logging

from .session import STORED, VISIT, SessionError
from .window_common import WindowPart

log = logging.getLogger("bctscan_ui.main")


def _landmark_words(record) -> str:
    if record is None:
        return "Landmarks proposed from the surface (none saved with this visit)."
    return f"Landmarks saved by {record.get('placed_by') or 'an earlier version'}."


class HistoryPagesMixin(WindowPart):
    """The patient's visits and their stored results."""

    # ------------------------------------------------------------------ the visit list
    def on_visits_loaded(self, visits: list) -> None:
        """Measure the listed visits' results (newest first), one at a time, off the window."""
        todo = [v for v in reversed(visits) if getattr(v, "result", None) is not None]
        self._history_todo = todo
        if not todo:
            return
        job = self.jobs.get("visit-measures")
        if job is not None:
            job.cancel()  # another patient's (or an older) list: its end starts this one
            return
        self._measure_visits()

    def _measure_visits(self) -> None:
        todo, self._history_todo = getattr(self, "_history_todo", []), []
        adapter = self._study
        if not todo or adapter is None or adapter.operator is None:
            return
        table = self.patient_panel.visit_list
        found: dict = {}

        def work(progress, cancel):
            from .history import measures_of

            for v in todo:
                if cancel.is_set():
                    break
                try:
                    found[v.id] = measures_of(adapter.study, v.record, v.result, cancel=cancel)
                except Exception as exc:  # noqa: BLE001  one visit's trouble is said in its row
                    log.warning("visit %s not measured: %s", v.id, exc)
                    found[v.id] = exc
                progress(v.id, 1.0)
            return found

        def show(visit_id: str, _fraction: float) -> None:
            got = found.get(visit_id)
            if isinstance(got, dict):
                table.set_measures(visit_id, got["measures"])
            else:
                table.set_measures(visit_id, None, "not measured")

        self._run(
            "visit-measures",
            work,
            done=lambda _: self._measure_visits(),
            failed=self._visit_measures_failed,
            cancelled=self._measure_visits,
            progress=show,
            quiet=True,
        )

    def _visit_measures_failed(self, exc) -> None:
        log.warning("visit measures: %s", exc)
        self._measure_visits()

    # ------------------------------------------------------------------ a stored result
    def open_visit_result(self, patient, visit) -> None:
        """Show ``visit``'s stored result on the result screen (read only)."""
        if self.session.state != VISIT or "open-result" in self.jobs or "accept" in self.jobs:
            return
        adapter = self.study_for_ui()
        if adapter is None:
            return
        from .study import KIND_LABELS

        panel = self.patient_panel
        panel.open_button.setEnabled(False)
        words = f"{KIND_LABELS.get(visit.kind, visit.kind)} {visit.date}"
        panel.message.setText(f"Opening the result of the {words} visit…")

        def work(progress, cancel):
            from .history import load_stored_result
            from .procworker import shared

            stored = load_stored_result(adapter.study, patient.study_id, visit.record, words)
            # the same comparisons as a new result (change since the visit before, the side
            # view's contour error), in the same helper process
            cmp = shared().call(
                "bctscan_ui.processing:compare",
                stored.vertices,
                stored.faces,
                previous=stored.previous,
                side_path=stored.side_path,
                capture_dir=stored.capture_dir,
                progress=progress,
                cancel=cancel,
            )
            return stored, cmp

        def failed(exc) -> None:
            panel.message.setText(f"The result of the {words} visit could not be opened.")
            panel._update_buttons()
            self.fail(exc, "The stored result could not be opened")

        self._run(
            "open-result",
            work,
            done=lambda out: self._show_stored(adapter, patient, visit, *out),
            failed=failed,
            cancelled=panel._update_buttons,
        )

    def _show_stored(self, adapter, patient, visit, stored, cmp) -> None:
        from .model import ResultData, depth_map

        panel = self.patient_panel
        panel._update_buttons()
        if adapter is not self._study or adapter.operator is None:
            log.info("stored result not shown: logged out meanwhile")
            return
        try:
            self.session.open_stored(patient, visit)
        except SessionError as exc:  # the nurse moved on meanwhile (another patient, a capture)
            log.info("stored result not shown: %s", exc)
            return
        panel.message.setText("")
        v, f = stored.vertices, stored.faces
        data = ResultData(v, f, cmp.maps + [depth_map(v)], cmp.contour, cmp.note, cmp.summary)
        view = self.result_view
        view.set_result(data, f"Stored result · {stored.visit_label}")
        view.set_context(
            study=adapter.study,
            study_id=stored.study_id,
            visit_id=stored.visit.id,
            reconstruction_id=stored.recon.id,
            landmarks=stored.landmarks,
            landmarks_by=(stored.landmarks_record or {}).get("placed_by"),
        )
        made = stored.recon.created_at
        when = (made.astimezone() if made.tzinfo else made).strftime("%Y-%m-%d %H:%M")
        who = stored.capture.operator or "an unknown operator"
        view.set_stored(True, f"Scanned by {who}; result stored {when} (read only).")
        self._stored_result = stored
        self._measure_stored(stored)
        self.stage_changed.emit("stored")

    def _measure_stored(self, stored) -> None:
        """The measures of the result on screen (kept ones at once, else measured now)."""
        view = self.result_view
        view.measures.set_waiting("Measuring the volumes and distances…")
        adapter = self._study
        if adapter is None:
            return

        def work(progress, cancel):
            from .history import measures_of, stored_landmarks

            found = measures_of(adapter.study, stored.visit, stored.recon, cancel=cancel)
            _, record = stored_landmarks(adapter.study, stored.visit, stored.recon)
            return found, record

        def done(out) -> None:
            found, record = out
            if self.session.state != STORED or self._stored_result is not stored:
                return
            view.measures.show_measures(found["measures"], _landmark_words(record))
            self.patient_panel.visit_list.set_measures(stored.visit.id, found["measures"])

        def failed(exc) -> None:
            view.measures.set_waiting("Not measured.")
            self.fail(exc, "The result could not be measured")

        job = self.jobs.get("result-measures")
        if job is not None:
            job.cancel()
        self._run("result-measures", work, done=done, failed=failed, quiet=True)

    def landmarks_saved(self, record: dict) -> None:
        """Landmarks corrected on a stored result: its measures follow them."""
        stored = getattr(self, "_stored_result", None)
        if self.session.state == STORED and stored is not None:
            self._measure_stored(stored)
