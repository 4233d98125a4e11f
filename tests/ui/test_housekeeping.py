"""Working captures live only until the scan is saved or dropped (the archive keeps the saved
ones); nothing outside the working folder is ever deleted."""

from __future__ import annotations

import shutil

import pytest


def test_only_folders_inside_the_working_folder_are_deleted(tmp_path):
    from bctscan_ui.main_window import remove_working_capture

    work = tmp_path / "captures"
    inside, outside = work / "20261215-0001", tmp_path / "elsewhere"
    for d in (inside, outside):
        d.mkdir(parents=True)
        (d / "left.png").write_bytes(b"x")
    assert not remove_working_capture(outside, work) and outside.is_dir()
    assert not remove_working_capture(work, work) and work.is_dir()  # never the folder itself
    assert not remove_working_capture(None, work)
    assert remove_working_capture(inside, work) and not inside.exists()


@pytest.mark.gui
@pytest.mark.parametrize("how", ["retake", "change patient"])
def test_a_dropped_scan_leaves_no_working_capture(app, qtbot, settings, sim_small, error_sink, how):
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
    panel.id_edit.setText("BCT-0600")
    panel.find_button.click()
    panel.new_visit_button.click()
    panel.start_button.click()
    # a capture in the working folder (copied from a virtual one instead of taken by the rig)
    work = Path(settings.captures_dir) / "20261215-120000-abcdef01"
    shutil.copytree(sim_small, work)
    cf = CaptureFolder(work)
    left, right = cf.read("left"), cf.read("right")
    win.session.captured(Shot(cf, left, right, check_pair(left, right, cf.skew_s), cf.skew_s))
    win.session.checked()
    if how == "retake":
        win.review_page.retake_button.click()
        assert win.stack.currentWidget() is win.capture_page
    else:
        win.change_patient.click()
        assert (
            win.stack.currentWidget() is win.patient_panel and win.who.text() == "No patient chosen"
        )
    assert not work.exists() and sim_small.is_dir()
    assert error_sink.shown == []
