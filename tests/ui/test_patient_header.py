"""The header always names the session's patient: typing another study ID drops the one found
before, Change patient clears it, and a visit can only start for the patient in the header."""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.gui]


def test_typing_another_id_clears_the_patient_in_the_header(app, qtbot, settings, error_sink):
    from bctscan_ui.main_window import MainWindow
    from bctscan_ui.rigs import RigHandle

    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig in this test"])
    )
    qtbot.addWidget(win)
    win.show()
    win.login("nurse.kim", "kim-pass-1")
    panel = win.patient_panel
    qtbot.keyClicks(panel.id_edit, "BCT-0700")
    panel.find_button.click()
    assert "BCT-0700" in win.who.text() and win.session.patient_id == "BCT-0700"
    panel.new_visit_button.click()
    assert panel.start_button.isEnabled()
    # one more character: that is another patient, not yet looked up
    qtbot.keyClicks(panel.id_edit, "1")
    assert win.who.text() == "No patient chosen" and win.session.patient is None
    assert not panel.start_button.isEnabled() and panel.visit_list.count() == 0
    panel.find_button.click()
    assert "BCT-07001" in win.who.text()
    panel.new_visit_button.click()
    panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page
    assert win.session.patient_id == "BCT-07001" and "BCT-07001" in win.capture_page.title.text()
    # back to the visits: the same patient, the visit to choose again
    win.capture_page.back_button.click()
    assert win.stack.currentWidget() is panel and win.who.text() == "Patient <b>BCT-07001</b>"
    assert panel.patient.study_id == "BCT-07001" and panel.visit_list.count() == 1
    panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page
    win.change_patient.click()
    assert win.who.text() == "No patient chosen" and panel.id_edit.text() == ""
    assert win.focusWidget() is panel.id_edit
    assert error_sink.shown == []


def test_pictures_taken_for_one_patient_never_land_on_the_next(
    app, qtbot, settings, sim_small, error_sink
):
    """The capture finishes after the nurse moved on to another patient: the pictures are
    dropped, not bound to the patient now on screen."""
    import shutil
    from pathlib import Path

    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder
    from bctscan_ui.main_window import MainWindow, Shot
    from bctscan_ui.rigs import RigHandle

    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig in this test"])
    )
    qtbot.addWidget(win)
    win.show()
    win.login("nurse.kim", "kim-pass-1")
    panel = win.patient_panel
    for sid in ("BCT-0800", "BCT-0801"):
        panel.id_edit.setText(sid)
        panel.find_button.click()
        panel.new_visit_button.click()
        panel.start_button.click()
        if sid == "BCT-0800":
            taken_for = (win.session.patient_id, win.visit.id)
            win.change_patient.click()
    assert win.session.patient_id == "BCT-0801" and win.session.state == "positioning"
    work = Path(settings.captures_dir) / "late-capture"
    shutil.copytree(sim_small, work)
    cf = CaptureFolder(work)
    left, right = cf.read("left"), cf.read("right")
    win._captured(Shot(cf, left, right, check_pair(left, right, cf.skew_s), cf.skew_s), taken_for)
    assert win.session.state == "positioning" and win.session.shot is None
    assert win.stack.currentWidget() is win.capture_page and not work.exists()
    assert error_sink.shown == []
