"""The nurse's flow on the virtual rig, with the real library: patient -> capture -> quality
checks -> processing -> result -> accept -> stored; and Cancel mid-processing.

The event loop is watched by a 5 ms QTimer heartbeat while the worker runs: the longest gap
must stay under 100 ms.
"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

pytestmark = [pytest.mark.gui, pytest.mark.slow]

log = logging.getLogger(__name__)

#: The UI must never stall longer than this while processing, ms.
MAX_STALL_MS = 100.0


def _choose_patient(win, qtbot, study_id="BCT-0007", kind="post-op"):
    panel = win.patient_panel
    panel.id_edit.setText(study_id)
    panel.find_button.click()
    panel.kind_combo.setCurrentIndex(panel.kind_combo.findData(kind))
    panel.new_visit_button.click()
    panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page


def test_capture_check_process_accept_store(
    app, qtbot, settings, calib_file, error_sink, screenshot, record_property, heartbeat, caplog
):
    from PySide6.QtCore import Qt

    from bctscan.store import Study
    from bctscan_ui.main_window import MainWindow

    settings.calibration = str(calib_file)
    win = MainWindow(settings)
    qtbot.addWidget(win)
    win.show()
    # no cameras on this machine: the virtual rig is opened by default
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=120000)
    assert win.handle.kind == "virtual", win.handle
    assert "virtual rig" in win.handle.note
    assert win.rig_state.ready, [i.text for i in win.rig_state.items]
    assert "error 0." in win.status_bar.label("calib").text()
    win.login("nurse.kim", "kim-pass-1")
    _choose_patient(win, qtbot)
    assert win.capture_page.capture_button.isEnabled()
    # the virtual rig's live view reaches the positioning screen
    qtbot.waitUntil(lambda: win.capture_page.preview.pixmap is not None, timeout=60000)
    screenshot(win, "capture")
    qtbot.wait(1200)  # a few preview frames: none of them is a line in the log
    assert not [
        r for r in caplog.records if r.levelno >= logging.INFO and "preview" in r.getMessage()
    ]

    stages = []
    win.stage_changed.connect(stages.append)
    hb = heartbeat
    processing_gaps = []

    # The worker window: processing ("processing" -> "surface-ready": reconstruction and the
    # comparison with the true surface, in the worker process). Then the GUI thread draws the
    # 3D view (one VTK frame; software GL under Xvfb), timed separately below.
    import time as _time

    marks = {}

    def on_stage(s):
        marks.setdefault(s, _time.perf_counter())
        if s == "processing":
            hb.start()
        elif s in ("surface-ready", "failed", "cancelled") and hb.timer.isActive():
            hb.stop()
            processing_gaps.append((s, hb.max_gap_ms, hb.worst(3)))

    win.stage_changed.connect(on_stage)

    stage_times = []
    win.stage_changed.connect(
        lambda st: stage_times.append(
            (st, round(_time.perf_counter() - hb.t0, 2) if hb.t0 else None)
        )
    )
    # the Space bar takes the picture (the button has the focus)
    qtbot.keyClick(win.capture_page.capture_button, Qt.Key.Key_Space)
    assert "capture" in win.jobs
    assert not win.capture_page.capture_button.isEnabled()
    qtbot.waitUntil(lambda: "review" in stages, timeout=300000)
    # the projector showed the slide during the shot (in a window: Xvfb has one screen)
    assert win.projector.last is not None and win.projector.last.ndim == 2
    qa = win.shot.qa
    assert qa.ok, [(c.key, c.text) for c in qa.failed()]
    assert set(win.review_page.qa_rows) == {"exposure", "stripes", "landmark", "timing", "framing"}
    assert all(lab.property("level") == "ok" for lab in win.review_page.qa_rows.values())
    qtbot.waitUntil(
        lambda: len(win.review_page.stages.order) >= 5 or "result" in stages, timeout=120000
    )
    if "surface-ready" not in stages:
        hb.pause()  # the test's own screenshot is not the app's stall
        screenshot(win, "quality-check-and-processing")
        hb.resume()
    qtbot.waitUntil(lambda: "result" in stages or "failed" in stages, timeout=300000)
    assert "failed" not in stages, error_sink.shown
    assert win.stack.currentWidget() is win.result_view
    assert len(win.review_page.stages.order) >= 5  # one bar per pipeline stage
    view = win.result_view
    # the input guard: nothing on the result screen takes a click in its first second
    assert not view.accept_button.isEnabled() or view.ready()
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    assert view.good and "consistent" in view.verdict.text() and view.verdict.isVisible()
    assert view.accept_button.text() == "Accept and save"
    names = [view.map_combo.itemText(i) for i in range(view.map_combo.count())]
    assert "Error vs the true surface" in names and "Depth from the cameras" in names
    assert view.mesh_view.plotter is not None and view.mesh_view.mesh.n_points == len(
        win.recon.vertices
    )
    assert view.contour.canvas is not None and view.contour.canvas.isVisible()
    assert "mean" in view.summary.text()
    view.map_combo.setCurrentIndex(names.index("Depth from the cameras"))
    view.map_combo.setCurrentIndex(0)
    qtbot.wait(200)
    screenshot(win, "result")

    max_gap = max(g for _, g, _ in processing_gaps)
    record_property("max_event_loop_stall_ms", round(max_gap, 1))
    print(
        f"\nevent-loop stalls while processing: {processing_gaps}; processing took "
        f"{marks['surface-ready'] - marks['processing']:.1f} s; showing the 3D result "
        f"{(marks['result'] - marks['surface-ready']) * 1000:.0f} ms; stages {stage_times}"
    )
    assert [s for s, _, _ in processing_gaps] == ["surface-ready"]
    for when, st in getattr(hb, "stacks", [])[-6:]:
        print(f"--- stalled at {when}s:\n{st}")
    assert max_gap < MAX_STALL_MS, (
        f"the UI stalled {max_gap:.0f} ms while processing: {processing_gaps}"
    )

    view.accept_button.click()
    qtbot.waitUntil(lambda: "saved" in stages or bool(error_sink.shown), timeout=120000)
    assert error_sink.shown == []
    assert win.stack.currentWidget() is win.patient_panel
    assert "Saved: BCT-0007" in win.patient_panel.message.text()
    # the patient is cleared: empty, focused ID box, no visits, the header says so
    panel = win.patient_panel
    assert panel.id_edit.text() == "" and win.focusWidget() is panel.id_edit
    assert panel.visit_list.count() == 0 and not panel.start_button.isEnabled()
    assert win.who.text() == "No patient chosen" and win.session.patient is None
    assert not Path(win.session.last_saved.capture_path).is_relative_to(settings.captures_dir)
    assert list(Path(settings.captures_dir).iterdir()) == []  # the working copy is gone
    screenshot(win, "saved")
    saved = win.last_saved

    # the second patient: typing the ID updates the header, the scan is saved under it only
    qtbot.keyClicks(panel.id_edit, "BCT-0008")
    qtbot.keyClick(panel.id_edit, Qt.Key.Key_Return)
    assert "BCT-0008" in win.who.text() and "BCT-0007" not in win.who.text()
    panel.new_visit_button.click()
    panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page
    qtbot.waitUntil(win.capture_page.capture_button.isEnabled, timeout=60000)
    n_result = stages.count("result")
    win.capture_page.capture_button.click()
    qtbot.waitUntil(lambda: stages.count("result") > n_result or "failed" in stages, timeout=300000)
    assert win.session.scan.patient_id == "BCT-0008"
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    qtbot.keyClick(view.accept_button, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: stages.count("saved") == 2 or bool(error_sink.shown), timeout=120000)
    assert error_sink.shown == []
    assert win.who.text() == "No patient chosen"
    win.close()
    with Study.open(settings.study) as st:
        st.login("nurse.kim", "kim-pass-1")
        p = st.find_patient("BCT-0007")
        (v,) = st.visits(p)
        (c,) = st.captures(v)
        (r,) = st.reconstructions(c)
        assert c.id == saved.capture_id and r.id == saved.reconstruction_id
        assert c.qa["ok"] is True and r.metrics["points"] > 1000
        assert st.capture_folder(c).verify() == []
        (v2,) = st.visits(st.find_patient("BCT-0008"))
        assert len(st.captures(v2)) == 1 and len(st.captures(v)) == 1  # nothing under the first
        assert st.verify().ok


def test_cancel_mid_processing(app, qtbot, settings, calib_file, sim_small, error_sink, caplog):
    """Cancel stops the worker at the next stage; the nurse can retake or process again."""
    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder
    from bctscan_ui.main_window import MainWindow, Shot
    from bctscan_ui.rigs import RigHandle

    settings.calibration = str(calib_file)
    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig needed"])
    )
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=20000)
    from bctscan.calib import StereoCalibration

    win.calibration = StereoCalibration.load(calib_file)
    cf = CaptureFolder(sim_small)
    left, right = cf.read("left"), cf.read("right")
    win.login("nurse.kim", "kim-pass-1")
    _choose_patient(win, qtbot, "BCT-0009")
    # the pictures come from a capture folder instead of the rig
    win.session.captured(Shot(cf, left, right, check_pair(left, right, cf.skew_s), cf.skew_s))
    win.session.checked()
    stages = []
    win.stage_changed.connect(stages.append)
    assert win.stack.currentWidget() is win.review_page
    win.process()
    job = win.jobs["process"]
    assert win.review_page.cancel_button.isVisible()
    win.review_page.set_qa(win.shot.qa)
    qtbot.waitUntil(lambda: len(win.review_page.stages.order) >= 2, timeout=60000)
    win.review_page.cancel_button.click()
    qtbot.waitUntil(lambda: "cancelled" in stages or "result" in stages, timeout=60000)
    assert "cancelled" in stages and "result" not in stages
    assert job.outcome == "cancelled"
    assert "process" not in win.jobs
    assert win.stack.currentWidget() is win.review_page
    assert "cancelled" in win.review_page.proc_message.text().lower()
    assert win.review_page.process_button.isVisible() and win.review_page.retake_button.isVisible()
    assert not win.review_page.cancel_button.isVisible()
    assert win.review_page.title.text() == "Processing cancelled"
    assert "processing" not in win.windowTitle()
    assert error_sink.shown == []  # cancelling is not an error
    # ... nor a warning or a traceback in the log: one INFO line says it was cancelled
    assert not [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert not [r for r in caplog.records if "Traceback" in r.getMessage() or r.exc_info]
    assert any("cancelled" in r.getMessage() and r.levelno == logging.INFO for r in caplog.records)
    # the pictures stay for "Process again"; Retake deletes nothing outside the working folder
    win.retake()
    assert sim_small.is_dir()
