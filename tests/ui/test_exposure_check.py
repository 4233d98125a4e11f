"""The exposure check on the positioning screen, on the virtual rig 2 stops over-exposed.

The check runs the library's assistant in a worker (progress line, Cancel), ends with a good
test pair and shows per camera what it measured and proposes; Apply keeps the slide white
level alpha in the rig profile and the patient's settings in the store beside it; the capture
then projects the slide at alpha.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.ui.test_app_capture import SCALE, _calibration, _choose_patient

pytestmark = [pytest.mark.gui]


def _scene(stops: float):
    from bctscan.sim import named_scene

    cfg = named_scene("default")
    light = cfg.light.model_copy(update={"exposure": 2.0**stops})
    return cfg.model_copy(update={"name": f"default{stops:+g}", "light": light})


def _opener(stops: float):
    def opener(_settings, projector):
        from bctscan.sim import MirrorProjector, virtual_rig
        from bctscan_ui.rigs import RigHandle

        rig = virtual_rig(_scene(stops), 0, scale=SCALE)
        rig.projector = MirrorProjector(rig.projector, projector)
        return RigHandle(rig, "virtual", note="virtual rig (test)")

    return opener


def _window(qtbot, settings, tmp_path, stops=2.0, white_level=1.0):
    from bctscan.rig import RigProfile
    from bctscan_ui.exposure_check import with_white_level
    from bctscan_ui.main_window import MainWindow

    profile = tmp_path / "rig.json"
    with_white_level(RigProfile(), white_level).save(profile)
    settings.rig_profile = str(profile)
    settings.calibration = str(_calibration(tmp_path))
    win = MainWindow(settings, rig_opener=_opener(stops))
    qtbot.addWidget(win)
    win.resize(1280, 720)
    win.show()
    qtbot.waitUntil(
        lambda: win.rig_state is not None and win.calibration is not None, timeout=120000
    )
    win.login("nurse.kim", "kim-pass-1")
    _choose_patient(win, "BCT-0202")
    win.process = lambda: None  # the surface is not this test's business
    return win, profile


def test_exposure_check_two_stops_over_ends_good_and_apply_keeps_alpha(
    app, qtbot, settings, tmp_path, error_sink, screenshot
):
    from bctscan.rig import RigProfile

    win, profile = _window(qtbot, settings, tmp_path)
    panel = win.capture_page.exposure
    lines = []
    shown = panel.set_progress
    panel.set_progress = lambda text: (lines.append(text), shown(text))
    assert panel.check_button.isEnabled()
    panel.check_button.click()
    assert "exposure" in win.jobs and panel.cancel_button.isVisible()
    assert not win.capture_page.capture_button.isEnabled()  # no capture during the test pairs
    qtbot.waitUntil(lambda: "exposure" not in win.jobs, timeout=300000)
    assert error_sink.shown == []
    assert lines[0].startswith("Taking test pair 1") and any("Test pair 1:" in t for t in lines)
    patient, outcome = win.exposure_outcome
    res = outcome.result
    assert patient == "BCT-0202" and outcome.remote
    assert res.converged and 2 <= len(res.shots) <= 3
    first = res.shots[0].plan.cameras
    assert all(p.change_stops < -1.0 for p in first.values())  # it saw 2 stops too much light
    text = panel.result.text()
    assert panel.result.isVisible() and "Exposure good after" in text
    for role in ("Left", "Right"):
        assert f"{role} camera:" in text
    assert (
        "Proposed: good at" in text
        and "saturated" in text
        and "stop too bright" in text
        and "slide white level" in text.lower()
    )
    assert panel.apply_button.isVisible() and panel.apply_button.text() == "Apply"
    assert win.capture_page.capture_button.isEnabled()
    win.resize(1280, 720)
    screenshot(win, "positioning-exposure-check")
    # the positioning screen with the result fits 1280x720: nothing squeezed below its hint
    assert win.size().width() <= 1280 and win.size().height() <= 720
    assert win.capture_page.capture_button.height() >= 60
    assert panel.result.height() >= panel.result.heightForWidth(panel.result.width()) - 2

    panel.apply_button.click()
    qtbot.waitUntil(lambda: panel.apply_button.text() == "Applied", timeout=60000)
    assert error_sink.shown == []
    alpha = round(res.alpha, 4)
    assert RigProfile.load(profile).pattern.white_level == alpha
    assert win.handle.rig.profile.pattern.white_level == alpha
    store = json.loads(profile.with_name("rig.exposure.json").read_text())
    kept = store["patients"]["BCT-0202"]
    assert kept["alpha"] == pytest.approx(res.alpha)
    assert kept["exposures"]["left"]["shutter_s"] == pytest.approx(res.exposures["left"].shutter_s)
    assert "saved in the rig profile" in panel.progress.text()
    # the cameras are at the good settings
    for role in ("left", "right"):
        got = getattr(win.handle.rig, role).exposure()
        assert got[0] == pytest.approx(res.exposures[role].shutter_s)

    # the next check of this patient starts from the kept settings
    panel.set_progress = shown
    assert panel.check_button.isEnabled()
    panel.check_button.click()
    assert "exposure" in win.jobs
    qtbot.waitUntil(lambda: "exposure" not in win.jobs, timeout=300000)
    _, again = win.exposure_outcome
    assert again.started_from == "the settings kept for BCT-0202"
    assert again.result.converged and len(again.result.shots) == 1


def test_the_capture_projects_the_slide_at_the_profiles_alpha(
    app, qtbot, settings, tmp_path, error_sink
):
    from bctscan.rig import render_slide

    win, profile = _window(qtbot, settings, tmp_path, stops=0.0, white_level=0.5)
    assert win.handle.rig.profile.pattern.white_level == 0.5  # read from the profile file
    qtbot.waitUntil(win.capture_page.capture_button.isEnabled, timeout=60000)
    win.capture()
    qtbot.waitUntil(lambda: "capture" not in win.jobs, timeout=180000)
    assert error_sink.shown == []
    slide = win.projector.last
    full = render_slide(win.handle.rig.profile.pattern)
    assert slide.shape == full.shape and int(slide.max()) == 128
    assert np.array_equal(slide > 0, full > 0)
    rig_json = json.loads((Path(win.shot.folder.path) / "rig.json").read_text())
    assert rig_json["pattern"]["white_level"] == 0.5


def test_cancel_stops_the_check_after_the_test_pair(app, qtbot, settings, tmp_path, error_sink):
    win, _ = _window(qtbot, settings, tmp_path)
    panel = win.capture_page.exposure
    panel.check_button.click()
    panel.cancel_button.click()
    qtbot.waitUntil(lambda: "exposure" not in win.jobs, timeout=120000)
    assert error_sink.shown == []
    assert "cancelled" in panel.progress.text()
    assert not panel.result.isVisible() and not panel.apply_button.isVisible()
    assert getattr(win, "exposure_outcome", None) is None
    assert panel.check_button.isEnabled() and win.capture_page.capture_button.isEnabled()
