"""Progress the nurse can trust and words she understands: one overall bar over every stage
(100 % only when everything is done), readable stage names for every stage the pipeline
reports, an elapsed time, and no database URL, "rms" or broken grammar on screen."""

from __future__ import annotations

import pytest


def test_the_overall_bar_reaches_100_only_when_the_comparisons_are_done(app, qtbot):
    from bctscan_ui.review import PIPELINE_STAGES, StageProgress

    bar = StageProgress()
    qtbot.addWidget(bar)
    bar.reset(PIPELINE_STAGES + ("compare", "assess"), ("compare", "assess"))
    seen = []
    for i, st in enumerate(PIPELINE_STAGES):
        bar.update_stage(st, i / len(PIPELINE_STAGES))
        seen.append(bar.overall.value())
    bar.update_stage("done", 1.0)  # the surface is done, the comparisons are not
    after_surface = bar.overall.value()
    bar.update_stage("compare", 0.0)
    bar.update_stage("assess", 0.0)
    bar.update_stage("assess", 1.0)
    before_finish = bar.overall.value()
    assert seen == sorted(seen) and after_surface < before_finish < 100
    assert 80 <= after_surface <= 90
    bar.finish()
    assert bar.overall.value() == 100
    assert all(b.value() == 100 for b in (bar.bars[s] for s in bar.order))


def test_every_pipeline_stage_has_readable_words():
    import bctscan.recon as recon
    from bctscan_ui.review import PIPELINE_STAGES, STAGE_NAMES, stage_label

    assert tuple(recon.STAGES) == PIPELINE_STAGES
    for st in recon.STAGES:
        label = stage_label(st)
        assert label != st and "_" not in label and label[0].isupper(), label
        assert st in STAGE_NAMES  # also before the pipeline is loaded
    # a stage the pipeline may add later still reads as words
    assert stage_label("remove_islands") == "Remove islands"
    assert stage_label("refineEdgesICP") == "Refine edges alignment"
    assert stage_label("assess") == "Comparing with the reference"


def test_the_elapsed_time_counts_the_wait(app, qtbot):
    from bctscan_ui.review import ReviewPage

    page = ReviewPage()
    qtbot.addWidget(page)
    page.show()
    page.set_processing(True)
    assert page.elapsed.text() == "Elapsed 0:00"
    qtbot.waitUntil(lambda: page.elapsed.text() == "Elapsed 0:01", timeout=3000)
    page.set_processing(False)
    assert page.elapsed.text() == "Took 0:01."
    page.set_cancelled()
    assert page.title.text() == "Processing cancelled"
    page.set_processing(True)  # Process again
    assert page.title.text() == "Computing the surface…" and page.elapsed.text() == "Elapsed 0:00"
    page.set_processing(False)


def test_quality_check_sentences_read_well(sim_small):
    import numpy as np

    from bctscan.recon import check_capture as check_pair
    from bctscan.recon._capture_qa import _the_which
    from bctscan.rig import CaptureFolder

    assert _the_which(["left", "right"]) == "both pictures"
    assert _the_which(["right"]) == "the right picture"
    cf = CaptureFolder(sim_small)
    left, right = cf.read("left"), cf.read("right")
    w = left.shape[1]
    shifted = [np.roll(img, w // 3, axis=1) for img in (left, right)]  # off the side in both
    text = " ".join(c.text + " " + c.fix for c in check_pair(*shifted, 0.0).checks)
    assert "the both" not in text


@pytest.mark.gui
def test_the_login_dialog_names_a_folder_not_a_database_url(app, qtbot, settings, error_sink):
    from PySide6.QtWidgets import QLabel

    from bctscan_ui.main_window import MainWindow
    from bctscan_ui.rigs import RigHandle

    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig in this test"])
    )
    qtbot.addWidget(win)
    win.show()
    win.login_button.click()
    dlg = win._login_dialog
    text = " ".join(lab.text() for lab in dlg.findChildren(QLabel))
    assert "://" not in text and "sqlite" not in text.lower()
    assert settings.study in text
    dlg.close()


@pytest.mark.gui
def test_the_status_bar_speaks_of_error_not_rms(app, qtbot, settings, calib_file):
    from bctscan_ui.rig_status import calibration_item

    item, _todo, _cal = calibration_item(str(calib_file))
    assert "RMS" not in item.text and "rms" not in item.text and "error" in item.text
