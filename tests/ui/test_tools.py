"""The researcher's and engineer's screens: calibration wizard, reprocess, mannequin
validation, settings — real widgets, the real library, the virtual rig's small scene."""

from __future__ import annotations

import json
import shutil

import pytest

pytestmark = [pytest.mark.gui]


def _wait_idle(qtbot, wiz, timeout=300000):
    qtbot.waitUntil(lambda: not wiz.queue and not wiz._busy(), timeout=timeout)


@pytest.mark.slow
def test_calibration_wizard_counts_good_pairs_and_calibrates(
    app, qtbot, settings, sim_small, error_sink, screenshot
):
    from bctscan_ui.calib_wizard import CalibrationWizard

    wiz = CalibrationWizard(settings)
    qtbot.addWidget(wiz)
    wiz.show()
    wiz.add_from_folder(sim_small)  # the virtual capture's calib/ views and its board.json
    board = json.loads((sim_small / "calib" / "board.json").read_text())
    assert (wiz.cols.value(), wiz.rows.value()) == (board["cols"], board["rows"])
    _wait_idle(qtbot, wiz)
    n = len(list((sim_small / "calib").glob("left_*.jpg")))
    assert wiz.pairs.count() == n
    good = len(wiz.session.good_pairs)
    assert good >= 6 and f"Good pairs: {good} of {n}" == wiz.count.text()
    assert wiz.rms.text().startswith("Running RMS: ") and wiz.rms.text().endswith(" px")
    assert wiz.advice.text().startswith("Next: ")
    assert wiz.calibrate_button.isEnabled()
    with qtbot.waitSignal(wiz.finished_calibrating, timeout=300000) as blocker:
        wiz.calibrate_button.click()
    assert blocker.args == [True], wiz.verdict.text()
    assert "Calibration saved and in use" in wiz.verdict.text()
    assert settings.calibration.endswith(".json")
    from bctscan.calib import StereoCalibration

    cal = StereoCalibration.load(settings.calibration)
    assert cal.rms_px < 1.0 and cal.image_size == (1504, 1000)
    screenshot(wiz, "calibration-wizard")
    assert error_sink.shown == []


def test_calibration_wizard_refuses_a_bad_calibration_with_advice(
    app, qtbot, settings, sim_small, tmp_path, error_sink, screenshot
):
    from bctscan_ui.calib_wizard import CalibrationWizard

    few = tmp_path / "few"
    few.mkdir()
    for name in ("left_00.jpg", "right_00.jpg", "left_01.jpg", "right_01.jpg", "board.json"):
        shutil.copy(sim_small / "calib" / name, few / name)
    settings.calibration = ""
    wiz = CalibrationWizard(settings)
    qtbot.addWidget(wiz)
    wiz.show()
    wiz.add_from_folder(few)
    _wait_idle(qtbot, wiz)
    assert wiz.count.text() == "Good pairs: 2 of 2"
    assert "more pairs needed" in wiz.advice.text()
    with qtbot.waitSignal(wiz.finished_calibrating, timeout=120000) as blocker:
        wiz.calibrate_button.click()
    assert blocker.args == [False]
    text = wiz.verdict.text()
    assert text.startswith("Calibration refused") and "Follow the advice" in text
    assert wiz.verdict.property("level") == "bad"
    assert settings.calibration == ""  # nothing saved, nothing in use
    assert error_sink.shown == []  # a refusal is advice on the page, not an error dialog
    screenshot(wiz, "calibration-refused")


@pytest.mark.slow
def test_reprocess_an_image_pair_from_disk(
    app, qtbot, settings, sim_small, calib_file, error_sink, screenshot
):
    from bctscan_ui.reprocess import ReprocessDialog

    dlg = ReprocessDialog(settings)
    qtbot.addWidget(dlg)
    dlg.show()
    dlg.capture.setText(str(sim_small))
    dlg.fill_from_capture()
    assert dlg.left.text().endswith("left.jpg") and dlg.right.text().endswith("right.jpg")
    dlg.calib.setText(str(calib_file))
    with qtbot.waitSignal(dlg.finished_run, timeout=300000) as blocker:
        dlg.run_button.click()
    assert blocker.args == ["done"], error_sink.shown
    names = [dlg.result.map_combo.itemText(i) for i in range(dlg.result.map_combo.count())]
    assert names[0] == "Error vs the true surface"
    assert dlg.result.mesh_view.mesh.n_points > 1000
    assert dlg.save_button.isEnabled()
    screenshot(dlg, "reprocess")


def test_reprocess_with_a_calibration_for_another_size_is_a_plain_error(
    app, qtbot, settings, sim_small, tmp_path, error_sink
):
    """An error becomes a dialog saying what to do — no traceback on screen."""
    import numpy as np

    from bctscan.calib import StereoCalibration
    from bctscan_ui.reprocess import ReprocessDialog

    e3 = np.eye(3)
    K = np.array([[1000.0, 0, 320], [0, 1000, 240], [0, 0, 1]])
    P = np.hstack([K, np.zeros((3, 1))])
    bad = StereoCalibration(
        (640, 480),
        K,
        np.zeros(5),
        K,
        np.zeros(5),
        e3,
        np.array([-400.0, 0, 0]),
        e3,
        e3,
        P,
        P,
        np.eye(4),
        rms_px=0.3,
    )
    bad.save(tmp_path / "other.json")
    dlg = ReprocessDialog(settings)
    qtbot.addWidget(dlg)
    dlg.capture.setText(str(sim_small))
    dlg.fill_from_capture()
    dlg.calib.setText(str(tmp_path / "other.json"))
    with qtbot.waitSignal(dlg.finished_run, timeout=120000) as blocker:
        dlg.run_button.click()
    assert blocker.args == ["failed"]
    (shown,) = error_sink.shown
    assert "640x480" in shown.what and "1504x1000" in shown.what
    assert "Traceback" not in shown.what + shown.todo and shown.todo


@pytest.mark.slow
def test_mannequin_validation_shows_numbers_plot_and_map(
    app, qtbot, settings, sim_small, calib_file, error_sink, screenshot
):
    from bctscan_ui.validation import ValidationWindow

    win = ValidationWindow(settings)
    qtbot.addWidget(win)
    win.show()
    win.capture.setText(str(sim_small))
    win.own_calib.setChecked(False)
    win.calib.setText(str(calib_file))
    with qtbot.waitSignal(win.finished_run, timeout=300000) as blocker:
        win.run_button.click()
    assert blocker.args == ["done"], error_sink.shown
    text = win.numbers.text()
    assert "Surface: mean" in text and "coverage" in text and "Contour vs" in text
    assert win.result.contour.canvas is not None and win.result.contour.canvas.isVisible()
    assert win.output.metrics["accuracy"]["n_vertices"] == len(win.output.recon.vertices)
    screenshot(win, "mannequin-validation")


def test_settings_dialog_saves_to_the_config_location(app, qtbot, settings, tmp_path, screenshot):
    from bctscan_ui.settings import Settings
    from bctscan_ui.settings_dialog import SettingsDialog

    dlg = SettingsDialog(settings)
    qtbot.addWidget(dlg)
    dlg.show()
    dlg.captures.setText(str(tmp_path / "elsewhere"))
    dlg.scene.setCurrentText("hard")
    dlg.operator.setText("nurse.kim")
    screenshot(dlg, "settings")
    dlg.accept()
    again = Settings()
    assert again.captures_dir == str(tmp_path / "elsewhere")
    assert again.scene == "hard" and again.operator == "nurse.kim"


def test_error_dialog_screenshot(app, qtbot, screenshot):
    from PySide6.QtWidgets import QApplication, QMessageBox

    from bctscan.errors import DeviceError
    from bctscan_ui import errors
    from bctscan_ui.errors import ErrorSink

    ErrorSink.instance().show_dialogs = True
    errors.report(
        DeviceError(
            "right camera (Nikon D70s) failed to take a picture (I/O error); "
            "check the lens cap, focus mode (manual) and memory card"
        ),
        title="The picture could not be taken",
    )
    box = [
        w for w in QApplication.topLevelWidgets() if isinstance(w, QMessageBox) and w.isVisible()
    ][-1]
    qtbot.wait(50)
    screenshot(box, "error-dialog")
    box.close()


@pytest.mark.slow
def test_first_start_on_the_virtual_rig_calibrate_then_capture_is_enabled(
    app, qtbot, settings, error_sink
):
    """No cameras, no calibration: red line says to calibrate; the wizard takes the virtual
    rig's chessboard views, calibrates, and Capture becomes available."""
    from bctscan_ui.main_window import MainWindow

    win = MainWindow(settings)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=120000)
    assert win.handle.kind == "virtual"
    assert win.status_bar.property("level") == "bad"
    assert "No calibration" in win.status_bar.todo_label.text()
    assert "calibration" in win.capture_blocker().lower()
    win.findChild(type(win.menuBar().actions()[0]), "actionCalibrate").trigger()
    wiz = win._dialog
    assert wiz.take_pair.isEnabled() and "virtual" in wiz.take_pair.text()
    wiz.take_pair.click()
    qtbot.waitUntil(
        lambda: wiz.pairs.count() >= 6 and not wiz.queue and not wiz._busy(), timeout=300000
    )
    with qtbot.waitSignal(wiz.finished_calibrating, timeout=300000) as blocker:
        wiz.calibrate_button.click()
    assert blocker.args == [True], wiz.verdict.text()
    assert wiz.advice.text() == ""  # the advice that led here is gone once it succeeded
    wiz.close()
    qtbot.waitUntil(lambda: win.calibration is not None and win.rig_state.ready, timeout=60000)
    assert "error 0." in win.status_bar.label("calib").text()
    assert win.capture_blocker() == ""
    assert "calibrat" not in win.capture_page.blocked.text().lower()  # the hint is gone
    assert error_sink.shown == []


def test_calibration_wizard_takes_a_charuco_board(
    app, qtbot, settings, tmp_path, error_sink, screenshot
):
    """ChArUco pairs (partly outside the pictures) through the wizard; the board fields come
    from the folder's board.json, and an impossible board is a dialog, not a traceback."""
    from bctscan.calib import parse_charuco
    from bctscan_ui.calib_wizard import CalibrationWizard
    from tests.fixtures_calib import SyntheticRig
    from tests.fixtures_charuco import render_charuco_pairs

    spec = parse_charuco("charuco:11x8:40:30:DICT_5X5_100")
    render = render_charuco_pairs(tmp_path / "ch", SyntheticRig.default(0.4), spec, n_views=8)
    (tmp_path / "ch" / "board.json").write_text(
        json.dumps(
            {
                "type": "charuco",
                "cols": 11,
                "rows": 8,
                "square_mm": 40,
                "marker_mm": 30,
                "dictionary": "DICT_5X5_100",
            }
        )
    )
    wiz = CalibrationWizard(settings)
    qtbot.addWidget(wiz)
    wiz.show()
    assert not wiz.charuco_row.isVisible()
    wiz.add_from_folder(tmp_path / "ch")
    assert (
        wiz.is_charuco
        and wiz.charuco_row.isVisible()
        and wiz.count_words.text().startswith("squares")
    )
    _wait_idle(qtbot, wiz)
    assert wiz.session.charuco == spec
    assert len(wiz.session.good_pairs) == 8 and render.partial >= 1
    assert (
        wiz.count.text() == "Good pairs: 8 of 8"
        and "corners found in both images" in wiz.pairs.item(0).text()
    )
    assert not wiz.board_type.isEnabled()  # the board cannot change mid-calibration
    assert error_sink.shown == []
    screenshot(wiz, "calibration-wizard-charuco")

    bad = CalibrationWizard(settings)
    qtbot.addWidget(bad)
    bad.board_type.setCurrentIndex(1)
    bad.cols.setValue(30)
    bad.rows.setValue(30)
    bad.dictionary.setCurrentText("DICT_4X4_50")  # 450 markers, 50 in the dictionary
    bad.add_images(render.left[0], render.right[0], "p1")
    assert error_sink.shown and "only 50" in error_sink.shown[-1].what
    assert bad.session is None and bad.pairs.count() == 0
