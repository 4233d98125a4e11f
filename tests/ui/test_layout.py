"""The app fits a 1366x768 laptop: no screen needs more than 1280x720, long messages wrap, the
default window leaves the status bar on screen. ``make screenshots`` saves each main screen at
1366x768 and 1920x1080."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.gui]

MAX_W, MAX_H = 1280, 720
SIZES = ((1366, 768), (1920, 1080))


def _fits(widget) -> tuple[int, int]:
    from PySide6.QtWidgets import QApplication

    QApplication.processEvents()
    hint = widget.minimumSizeHint().expandedTo(widget.minimumSize())
    assert hint.width() <= MAX_W and hint.height() <= MAX_H, (hint.width(), hint.height())
    return hint.width(), hint.height()


def _shots(win, screenshot, name):
    """Save the window at each laptop/desktop size, and check it can be laid out there."""
    for w, h in SIZES:
        win.resize(w, h)
        screenshot(win, f"{name}-{w}x{h}")
        assert win.status_bar.isVisible()
        assert win.status_bar.geometry().bottom() <= win.centralWidget().height()


def folder_rig_missing_right(folder):
    """A real rig (folder-replay left camera) whose right camera is not connected."""
    import cv2

    from bctscan.rig import FolderCamera, NullProjector, Rig, RigProfile

    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "left_01.png"), np.full((40, 60), 128, np.uint8))
    return Rig(
        RigProfile(name="clinic", kind="folder"),
        FolderCamera(folder, "left*", name="left"),
        None,
        NullProjector(),
    )


def _grid(n=30):
    y, x = np.mgrid[0:n, 0:n].astype(float) * 8.0
    v = np.column_stack([x.ravel(), y.ravel(), 1300.0 + 0.02 * (x.ravel() - 120) ** 2 / 10])
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    return v, np.vstack([np.column_stack([a, b, c]), np.column_stack([b, d, c])]).astype(np.int32)


def test_every_screen_fits_1280x720(
    app, qtbot, settings, calib_file, sim_small, tmp_path, error_sink, screenshot
):
    from bctscan.calib import StereoCalibration
    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder
    from bctscan_ui.main_window import MainWindow, Shot
    from bctscan_ui.model import ResultData, depth_map
    from bctscan_ui.rigs import RigHandle

    win = MainWindow(
        settings,
        rig_opener=lambda s, p: RigHandle(folder_rig_missing_right(tmp_path / "replay"), "folder"),
    )
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=20000)
    # the default window fits a 1366x768 screen, status bar included
    assert win.width() <= 1366 and win.height() <= 768 - 40
    _fits(win)
    _shots(win, screenshot, "patient")
    win.login("nurse.kim", "kim-pass-1")
    panel = win.patient_panel
    panel.id_edit.setText("BCT-0400")
    panel.find_button.click()
    panel.new_visit_button.click()
    panel.start_button.click()
    # capture blocked: the long reason wraps instead of widening the window
    assert not win.capture_page.capture_button.isEnabled()
    assert win.capture_page.blocked.isVisible() and win.capture_page.blocked.wordWrap()
    assert "Cannot capture" in win.capture_page.blocked.text()
    _fits(win)
    _shots(win, screenshot, "capture-blocked")
    # the checks and processing
    win.calibration = StereoCalibration.load(calib_file)
    cf = CaptureFolder(sim_small)
    left, right = cf.read("left"), cf.read("right")
    win.session.captured(Shot(cf, left, right, check_pair(left, right, cf.skew_s), cf.skew_s))
    win.review_page.set_images(left, right)
    win.review_page.set_qa(win.shot.qa)
    win.session.checked()
    win.review_page.set_processing(True)
    _fits(win)
    long = (
        "Please retake: "
        + "the torso runs off the side of both pictures and the light is uneven " * 4
    )
    win.review_page.title.setText(long)
    win.patient_panel.message.setText(long)
    _fits(win)
    win.review_page.title.setText("Pictures checked — computing the surface…")
    _shots(win, screenshot, "processing")
    win.review_page.set_processing(False)
    # the result
    scan = win.session.processing()
    from bctscan.recon import Reconstruction
    from bctscan_ui.processing import ProcessOutput

    v, f = _grid()
    win._processed(
        scan,
        ProcessOutput(Reconstruction(v, f), ResultData(v, f, [depth_map(v)], None, "", ""), {}),
    )
    assert win.stack.currentWidget() is win.result_view
    _fits(win)
    win.result_view.clear()


@pytest.mark.slow
def test_the_validation_window_fits_and_shows_its_numbers(
    app, qtbot, settings, sim_small, calib_file, error_sink, screenshot
):
    from bctscan_ui.validation import ValidationWindow

    win = ValidationWindow(settings)
    qtbot.addWidget(win)
    win.show()
    _fits(win)
    win.capture.setText(str(sim_small))
    win.own_calib.setChecked(False)
    win.calib.setText(str(calib_file))
    with qtbot.waitSignal(win.finished_run, timeout=300000) as blocker:
        win.run_button.click()
    assert blocker.args == ["done"], error_sink.shown
    _fits(win)
    for w, h in SIZES:
        win.resize(w, h)
        screenshot(win, f"validation-{w}x{h}")
        numbers = win.numbers
        assert numbers.isVisible() and numbers.height() >= numbers.fontMetrics().height() * 2
        assert numbers.visibleRegion().boundingRect().height() >= numbers.fontMetrics().height() * 2
    assert "scale" in win.numbers.text()


def test_every_dialog_fits_1280x720(app, qtbot, settings, study_path, error_sink):
    from bctscan.store import Study
    from bctscan_ui.accounts import AccountsDialog
    from bctscan_ui.calib_wizard import CalibrationWizard
    from bctscan_ui.lock import LockDialog
    from bctscan_ui.login import LoginDialog
    from bctscan_ui.reprocess import ReprocessDialog
    from bctscan_ui.settings_dialog import SettingsDialog
    from bctscan_ui.study import StudyAdapter

    with Study.open(study_path, create=False) as st:
        st.login("admin", "admin-pass-1")
        adapter = StudyAdapter(st)
        dialogs = {
            "calibration-wizard": CalibrationWizard(settings),
            "reprocess": ReprocessDialog(settings),
            "settings": SettingsDialog(settings),
            "accounts": AccountsDialog(st),
            "login": LoginDialog(adapter, "nurse.kim", where=str(study_path)),
            "idle-lock": LockDialog(adapter, "nurse.kim", 10),
        }
        for name, dlg in dialogs.items():
            qtbot.addWidget(dlg)
            dlg.show()
            _fits(dlg)
            assert dlg.sizeHint().width() <= 1366 and dlg.sizeHint().height() <= 768, name
            dlg.close()
