"""The result screen cannot be saved by accident: a click aimed at Cancel never saves, and a
surface whose own verdict is "check" says to retake and needs an explicit "Save anyway".
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.gui]


def _window(qtbot, settings, calib_file):
    from bctscan.calib import StereoCalibration
    from bctscan_ui.main_window import MainWindow
    from bctscan_ui.rigs import RigHandle

    settings.calibration = str(calib_file)
    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig needed"])
    )
    qtbot.addWidget(win)
    win.resize(1280, 720)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=20000)
    win.calibration = StereoCalibration.load(calib_file)
    win.login("nurse.kim", "kim-pass-1")
    panel = win.patient_panel
    panel.id_edit.setText("BCT-0100")
    panel.find_button.click()
    panel.new_visit_button.click()
    panel.start_button.click()
    return win


def _pictures(win, folder):
    """The pictures come from a capture folder instead of the rig."""
    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder
    from bctscan_ui.main_window import Shot

    cf = CaptureFolder(folder)
    left, right = cf.read("left"), cf.read("right")
    win.session.captured(Shot(cf, left, right, check_pair(left, right, cf.skew_s), cf.skew_s))
    win.session.checked()


def _saved_captures(settings):
    from bctscan.store import Study

    with Study.open(settings.study, create=False) as st:
        st.login("nurse.kim", "kim-pass-1")
        p = st.find_patient("BCT-0100")
        return sum(len(st.captures(v)) for v in st.visits(p))


@pytest.mark.slow
def test_a_click_at_cancel_right_after_processing_saves_nothing(
    app, qtbot, settings, calib_file, sim_small, error_sink
):
    from PySide6.QtCore import QPoint, Qt
    from PySide6.QtWidgets import QApplication

    win = _window(qtbot, settings, calib_file)
    _pictures(win, sim_small)
    stages = []
    win.stage_changed.connect(stages.append)
    win.process()
    cancel = win.review_page.cancel_button
    assert cancel.isVisible()
    where = cancel.mapToGlobal(cancel.rect().center())  # where the nurse's cursor rests
    hit = []

    def click_where_cancel_was(stage):
        if stage == "result":  # the instant the result replaces the processing screen
            w = QApplication.widgetAt(where)
            hit.append(w)
            if w is not None:
                qtbot.mouseClick(w, Qt.MouseButton.LeftButton, pos=w.mapFromGlobal(where))
                qtbot.keyClick(w, Qt.Key.Key_Return)

    win.stage_changed.connect(click_where_cancel_was)
    qtbot.waitUntil(lambda: "result" in stages or "failed" in stages, timeout=300000)
    assert "failed" not in stages, error_sink.shown
    view = win.result_view
    accept = view.accept_button
    # Accept is nowhere near Cancel's place
    a_rect = accept.rect().translated(accept.mapToGlobal(QPoint(0, 0)))
    assert not a_rect.contains(where)
    assert hit and hit[0] is not accept
    qtbot.wait(300)
    assert "saved" not in stages and "accept" not in win.jobs and win.session.state == "result"
    assert _saved_captures(settings) == 0
    # after the guard, the result takes the nurse's Accept
    qtbot.waitUntil(accept.isEnabled, timeout=5000)
    accept.click()
    qtbot.waitUntil(lambda: "saved" in stages or bool(error_sink.shown), timeout=120000)
    assert error_sink.shown == []
    assert _saved_captures(settings) == 1


def _check_output(vertices, faces):
    """What the worker process returns, for a surface whose own report says "check": the
    pipeline cannot be made to produce one on demand, so the record is built here (the
    boundary between the worker process and the window)."""
    from bctscan.recon import Reconstruction
    from bctscan.recon._qa import ReconstructionQA
    from bctscan_ui.model import ResultData, depth_map
    from bctscan_ui.processing import ProcessOutput

    report = ReconstructionQA(
        stripes_left=40,
        stripes_right=40,
        landmark_confidence_left=0.2,
        landmark_confidence_right=0.9,
        landmark_rows_left=30,
        landmark_rows_right=200,
        period_px_left=9.0,
        period_px_right=9.0,
        stripe_angle_deg_left=0.0,
        stripe_angle_deg_right=0.0,
        edges_left=1000,
        edges_right=1000,
        matches=900,
        outliers_dropped=10,
        off_plane_dropped=270,
        off_plane_fraction=0.3,
        plane_tolerance_periods=0.5,
        confidence_median=0.4,
        verdict="check",
        verdict_reasons=["30% of the matched points were not on their stripe's light plane"],
        rows_matched_fraction=0.45,
        points=len(vertices),
        triangles=len(faces),
    )
    recon = Reconstruction(vertices, faces, qa=report.as_dict(), report=report)
    view = ResultData(vertices, faces, [depth_map(vertices)], None, "", "A surface.")
    return ProcessOutput(recon, view, {"points": len(vertices)})


def _grid(n=20):
    y, x = np.mgrid[0:n, 0:n].astype(float) * 10.0
    v = np.column_stack([x.ravel(), y.ravel(), 1300.0 + 0.0 * x.ravel()])
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    return v, np.vstack([np.column_stack([a, b, c]), np.column_stack([b, d, c])]).astype(np.int32)


def test_a_check_verdict_says_retake_and_needs_save_anyway(
    app, qtbot, settings, calib_file, sim_small, error_sink, screenshot
):
    from PySide6.QtWidgets import QMessageBox

    win = _window(qtbot, settings, calib_file)
    _pictures(win, sim_small)
    stages = []
    win.stage_changed.connect(stages.append)
    scan = win.session.processing()
    win._processed(scan, _check_output(*_grid()))
    view = win.result_view
    assert win.stack.currentWidget() is view
    text = view.verdict.text()
    assert text.startswith("Please retake") and "light plane" in text
    assert "30%" in text and "look good" not in text and "consistent." not in text
    assert view.verdict.property("level") == "bad"
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    assert view.accept_button.text() == "Save anyway…"
    screenshot(win, "result-check-verdict")
    view.accept_button.click()
    box = win._confirm_box
    assert isinstance(box, QMessageBox) and box.isVisible()
    assert "did not pass" in box.text()
    assert "saved" not in stages and "accept" not in win.jobs  # nothing saved yet
    box.findChild(type(box.buttons()[0]), "saveAnyway").click()
    qtbot.waitUntil(lambda: "saved" in stages or bool(error_sink.shown), timeout=60000)
    assert error_sink.shown == []
    from bctscan.store import Study

    with Study.open(settings.study, create=False) as st:
        st.login("nurse.kim", "kim-pass-1")
        (v,) = st.visits(st.find_patient("BCT-0100"))
        (c,) = st.captures(v)
        (r,) = st.reconstructions(c)
        assert r.qa["verdict"] == "check" and r.metrics["saved_despite_verdict"] is True
        assert (
            r.metrics["verdict"]["good"] is False
            and "light plane" in r.metrics["verdict"]["reasons"][0]
        )


def test_retake_from_the_save_anyway_question_saves_nothing(
    app, qtbot, settings, calib_file, sim_small, error_sink
):
    win = _window(qtbot, settings, calib_file)
    _pictures(win, sim_small)
    scan = win.session.processing()
    win._processed(scan, _check_output(*_grid()))
    view = win.result_view
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    view.accept_button.click()
    box = win._confirm_box
    [b for b in box.buttons() if b.text() == "Retake"][0].click()
    assert win.stack.currentWidget() is win.capture_page and win.session.shot is None
    assert _saved_captures(settings) == 0


def test_a_good_surface_from_pictures_that_failed_a_check_is_not_called_good(
    app, qtbot, settings, calib_file, sim_small, error_sink
):
    """Processed anyway after a failed picture check: the result says so, whatever the surface."""
    import dataclasses

    from bctscan.recon import Check

    win = _window(qtbot, settings, calib_file)
    _pictures(win, sim_small)
    qa = win.session.shot.qa
    qa.checks.append(
        Check("timing", False, "The cameras fired 80 ms apart (limit 20 ms).", "Retake.")
    )
    out = _check_output(*_grid())
    good = dataclasses.replace(
        out.recon.report, verdict="good", verdict_reasons=[], off_plane_fraction=0.01
    )
    out.recon.report = good
    out.recon.qa = good.as_dict()
    scan = win.session.processing()
    win._processed(scan, out)
    text = win.result_view.verdict.text()
    assert text.startswith("Please retake") and "80 ms apart" in text
    assert not win.result_view.good


def test_change_patient_asks_before_dropping_an_unsaved_result(
    app, qtbot, settings, calib_file, sim_small, error_sink
):
    from PySide6.QtWidgets import QPushButton

    win = _window(qtbot, settings, calib_file)
    _pictures(win, sim_small)
    scan = win.session.processing()
    win._processed(scan, _check_output(*_grid()))
    win.change_patient.click()
    box = win._drop_box
    assert box.isVisible() and "BCT-0100" in box.text()
    [b for b in box.buttons() if b.text() == "Keep it"][0].click()
    assert win.session.state == "result" and win.stack.currentWidget() is win.result_view
    win.change_patient.click()
    win._drop_box.findChild(QPushButton, "dropScan").click()
    assert win.session.patient is None and win.stack.currentWidget() is win.patient_panel
    assert _saved_captures(settings) == 0
