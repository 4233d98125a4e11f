"""The keyboard: Space captures only where capturing is possible, Enter accepts a result (after
the input guard), R retakes, Esc cancels processing; focus is plain to see; a new visit is a
few Tabs from the study ID."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.gui]


def _window(qtbot, settings, calib_file=None, activate=None):
    from bctscan_ui.main_window import MainWindow
    from bctscan_ui.rigs import RigHandle

    if calib_file is not None:
        settings.calibration = str(calib_file)
    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig in this test"])
    )
    qtbot.addWidget(win)
    win.show()
    activate(win)
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=20000)
    if calib_file is not None:
        from bctscan.calib import StereoCalibration

        win.calibration = StereoCalibration.load(calib_file)
    win.login("nurse.kim", "kim-pass-1")
    return win


def _find(win, qtbot, sid="BCT-0500"):
    from PySide6.QtCore import Qt

    panel = win.patient_panel
    panel.id_edit.setFocus()
    qtbot.keyClicks(panel.id_edit, sid)
    qtbot.keyClick(panel.id_edit, Qt.Key.Key_Return)
    assert panel.patient is not None and panel.patient.study_id == sid


def _to_capture(win, qtbot, sid="BCT-0500"):
    _find(win, qtbot, sid)
    win.patient_panel.new_visit_button.click()
    win.patient_panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page


def _with_pictures(win, folder):
    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder
    from bctscan_ui.main_window import Shot

    cf = CaptureFolder(folder)
    left, right = cf.read("left"), cf.read("right")
    win.session.captured(Shot(cf, left, right, check_pair(left, right, cf.skew_s), cf.skew_s))
    win.session.checked()


def _result(win, activate):
    """A small surface as the worker process would return it (the boundary to the pipeline)."""
    from bctscan.recon import Reconstruction
    from bctscan.recon._qa import ReconstructionQA
    from bctscan_ui.model import ResultData, depth_map
    from bctscan_ui.processing import ProcessOutput

    n = 20
    y, x = np.mgrid[0:n, 0:n].astype(float) * 10.0
    v = np.column_stack([x.ravel(), y.ravel(), np.full(n * n, 1300.0)])
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    f = np.vstack([np.column_stack([a, b, c]), np.column_stack([b, d, c])]).astype(np.int32)
    rep = ReconstructionQA(
        40,
        40,
        0.9,
        0.9,
        200,
        200,
        9.0,
        9.0,
        0.0,
        0.0,
        1000,
        1000,
        900,
        0,
        5,
        0.005,
        0.5,
        0.9,
        "good",
        rows_matched_fraction=0.95,
        points=len(v),
        triangles=len(f),
    )
    out = ProcessOutput(
        Reconstruction(v, f, qa=rep.as_dict(), report=rep),
        ResultData(v, f, [depth_map(v)], None, "", ""),
        {},
    )
    scan = win.session.processing()
    win._processed(scan, out)
    assert win.stack.currentWidget() is win.result_view
    activate(win)  # the 3D view's native window took the activation (no window manager here)


def test_space_does_nothing_where_it_cannot_capture(app, qtbot, settings, activate, error_sink):
    from PySide6.QtCore import Qt

    win = _window(qtbot, settings, None, activate)
    rechecks = []
    win.status_bar.recheck.connect(lambda: rechecks.append(1))
    # on the patient page, with the focus on "Check again": Space does not re-detect the rig
    buttons = [
        b for b in win.status_bar.findChildren(type(win.login_button)) if "Check" in b.text()
    ]
    (check,) = buttons
    check.setFocus()
    qtbot.keyClick(check, Qt.Key.Key_Space)
    assert rechecks == [] and "rig" not in win.jobs
    # on the capture page with the capture blocked: nothing either
    _to_capture(win, qtbot)
    assert not win.capture_page.capture_button.isEnabled()
    qtbot.keyClick(win.capture_page, Qt.Key.Key_Space)
    assert "capture" not in win.jobs and rechecks == []
    # typing in the study ID box still types spaces
    win.go_patient()
    qtbot.keyClicks(win.patient_panel.id_edit, "a b")
    assert win.patient_panel.id_edit.text() == "a b"
    assert error_sink.shown == []


def test_enter_accepts_only_after_the_guard_and_r_retakes(
    app, qtbot, settings, activate, calib_file, sim_small, error_sink
):
    from PySide6.QtCore import Qt

    win = _window(qtbot, settings, calib_file, activate)
    _to_capture(win, qtbot)
    _with_pictures(win, sim_small)
    stages = []
    win.stage_changed.connect(stages.append)
    _result(win, activate)
    view = win.result_view
    qtbot.keyClick(view, Qt.Key.Key_Return)  # at once: too early
    qtbot.keyClick(win, Qt.Key.Key_R)
    assert "accept" not in win.jobs and win.session.state == "result"
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    # R retakes
    qtbot.keyClick(win.focusWidget() or win, Qt.Key.Key_R)
    assert win.stack.currentWidget() is win.capture_page and win.session.shot is None
    # and Enter accepts
    _with_pictures(win, sim_small)
    _result(win, activate)
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    assert win.focusWidget() is view.accept_button
    qtbot.keyClick(win.focusWidget(), Qt.Key.Key_Enter)
    qtbot.waitUntil(lambda: "saved" in stages or bool(error_sink.shown), timeout=60000)
    assert error_sink.shown == []
    assert win.patient_panel.id_edit.text() == ""


@pytest.mark.slow
def test_escape_cancels_processing(
    app, qtbot, settings, activate, calib_file, sim_small, error_sink
):
    from PySide6.QtCore import Qt

    win = _window(qtbot, settings, calib_file, activate)
    _to_capture(win, qtbot)
    _with_pictures(win, sim_small)
    stages = []
    win.stage_changed.connect(stages.append)
    win.process()
    assert "process" in win.jobs
    qtbot.waitUntil(lambda: len(win.review_page.stages.order) >= 1, timeout=60000)
    qtbot.keyClick(win.focusWidget() or win, Qt.Key.Key_Escape)
    qtbot.waitUntil(lambda: "cancelled" in stages or "result" in stages, timeout=60000)
    assert "cancelled" in stages and win.review_page.title.text() == "Processing cancelled"
    # R retakes from there
    qtbot.keyClick(win.focusWidget() or win, Qt.Key.Key_R)
    assert win.stack.currentWidget() is win.capture_page
    assert error_sink.shown == []


def test_a_new_visit_is_at_most_three_tabs_from_the_study_id(
    app, qtbot, settings, activate, error_sink
):
    from PySide6.QtCore import Qt

    win = _window(qtbot, settings, None, activate)
    _find(win, qtbot)
    panel = win.patient_panel
    panel.id_edit.setFocus()
    seen = []
    for _ in range(3):
        qtbot.keyClick(win.focusWidget(), Qt.Key.Key_Tab)
        seen.append(win.focusWidget())
    assert panel.new_visit_button in seen, [w.objectName() for w in seen]
    n_visits = panel.visit_list.count()
    panel.new_visit_button.setFocus()
    qtbot.keyClick(panel.new_visit_button, Qt.Key.Key_Space)  # Space is the capture key only
    assert panel.visit_list.count() == n_visits
    qtbot.keyClick(panel.new_visit_button, Qt.Key.Key_Return)  # Enter presses the focused button
    assert panel.visit_list.count() == n_visits + 1


def test_focus_is_plain_to_see(app, qtbot, settings, activate, error_sink):
    win = _window(qtbot, settings, None, activate)
    _find(win, qtbot)
    button = win.patient_panel.find_button
    win.patient_panel.id_edit.setFocus()
    qtbot.wait(50)
    plain = button.grab().toImage()
    button.setFocus()
    qtbot.wait(50)
    assert button.hasFocus()
    focused = button.grab().toImage()
    assert plain != focused
    # the frame's colour is in the focused picture's border
    from PySide6.QtGui import QColor

    edge = [QColor(focused.pixel(x, focused.height() // 2)).name() for x in range(0, 6)]
    assert "#e8a317" in edge, edge
