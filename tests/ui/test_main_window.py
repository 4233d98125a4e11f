"""Main window without the pipeline: red rig state, patient/visit panel, projector window."""

from __future__ import annotations

import threading

import cv2
import numpy as np


def folder_rig_missing_right(folder):
    """A real rig (folder-replay left camera) whose right camera is not connected."""
    from bctscan.rig import FolderCamera, NullProjector, Rig, RigProfile

    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "left_01.png"), np.full((40, 60), 128, np.uint8))
    profile = RigProfile(name="clinic", kind="folder")
    return Rig(profile, FolderCamera(folder, "left*", name="left"), None, NullProjector())


def test_missing_camera_shows_the_red_state_with_what_to_do(
    app, qtbot, settings, tmp_path, error_sink, screenshot
):
    from bctscan_ui.main_window import MainWindow
    from bctscan_ui.rigs import RigHandle

    def opener(_settings, _projector):
        return RigHandle(folder_rig_missing_right(tmp_path / "replay"), "folder")

    win = MainWindow(settings, rig_opener=opener)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=10000)
    bar = win.status_bar
    assert bar.property("level") == "bad"
    assert "not found" in bar.label("right").text()
    assert bar.label("right").property("level") == "bad"
    assert bar.label("left").property("level") == "ok"
    assert bar.todo_label.isVisible()
    todo = bar.todo_label.text()
    assert "Right camera not found" in todo and "USB cable" in todo
    assert "No calibration" in todo  # nothing loaded either: says how to get one
    assert not win.capture_page.capture_button.isEnabled()
    assert win.capture_blocker().startswith("Cannot capture")
    screenshot(win, "rig-red-state")
    assert error_sink.shown == []


def test_patient_and_visit_are_found_or_created(
    app, qtbot, settings, tmp_path, error_sink, screenshot
):
    from bctscan_ui.main_window import MainWindow
    from bctscan_ui.rigs import RigHandle

    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig in this test"])
    )
    qtbot.addWidget(win)
    win.show()
    panel = win.patient_panel
    # not logged in: the login dialog opens instead of a traceback
    qtbot.keyClicks(panel.id_edit, "BCT-0042")
    panel.find_button.click()
    assert win._login_dialog.isVisible()
    dlg = win._login_dialog
    qtbot.keyClicks(dlg.user, "nurse.kim")
    qtbot.keyClicks(dlg.password, "wrong")
    dlg.try_login()
    assert "Wrong user name or password" in dlg.message.text()
    dlg.password.clear()
    qtbot.keyClicks(dlg.password, "kim-pass-1")
    dlg.try_login()
    assert "nurse.kim" in win.operator_label.text()
    panel.find_button.click()
    assert "New patient BCT-0042 created" in panel.message.text()
    assert panel.visit_box.isEnabled() and panel.visit_list.count() == 0
    panel.kind_combo.setCurrentIndex(panel.kind_combo.findData("post-op"))
    panel.new_visit_button.click()
    assert panel.visit_list.count() == 1
    assert panel.current_visit().kind == "post-op"
    assert panel.start_button.isEnabled()
    screenshot(win, "patient-visit")
    # same ID again: found, not duplicated
    panel.id_edit.setText("BCT-0042")
    panel.find_button.click()
    assert "found" in panel.message.text() and panel.visit_list.count() == 1
    # a name instead of an ID is refused in plain words
    panel.id_edit.setText("Anna Smith")
    panel.find_button.click()
    assert "no spaces" in panel.message.text()
    with qtbot.waitSignal(panel.chosen, timeout=2000):
        panel.id_edit.setText("BCT-0042")
        panel.find_button.click()
        panel.visit_list.setCurrentRow(0)
        panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page
    assert "BCT-0042" in win.who.text()
    assert error_sink.shown == []


def test_projector_shows_the_slide_from_a_capture_thread(app, qtbot):
    from bctscan.rig import StripePattern, render_slide
    from bctscan_ui.projector import QtProjector

    proj = QtProjector(-1)
    slide = render_slide(StripePattern(width=640, height=360))
    t = threading.Thread(target=proj.show, args=(slide,))
    t.start()
    qtbot.waitUntil(lambda: not t.is_alive(), timeout=5000)
    assert proj.window.isVisible()
    assert proj.window.image is not None and proj.window.image.width() == 640
    assert "only one screen" in proj.note  # Xvfb has one screen: shown in a window, and said so
    proj.hide()
    assert not proj.window.isVisible()
    proj.window.close()
