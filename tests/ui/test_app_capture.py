"""The app's capture goes through the library's capture (``bctscan capture``'s path).

On the virtual rig: the capture folder records the per-camera trigger and file times and the
cameras' exposure; cameras that take remote settings are set and read back, and a setting a
camera did not take is a warning in the picture checks; a camera failing half way keeps the
picture that did arrive and the message says where.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytestmark = [pytest.mark.gui]

SCALE = 0.25


def _choose_patient(win, study_id="BCT-0101"):
    panel = win.patient_panel
    panel.id_edit.setText(study_id)
    panel.find_button.click()
    panel.kind_combo.setCurrentIndex(panel.kind_combo.findData("post-op"))
    panel.new_visit_button.click()
    panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page


def _virtual_opener(wrap=None, scene="default"):
    """A rig opener giving the quarter-size virtual rig (its cameras wrapped by ``wrap``)."""

    def opener(_settings, projector):
        from bctscan.sim import MirrorProjector, virtual_rig
        from bctscan_ui.rigs import RigHandle

        rig = virtual_rig(scene, 0, scale=SCALE)
        rig.projector = MirrorProjector(rig.projector, projector)
        if wrap is not None:
            rig.left, rig.right = wrap(rig.left, "left"), wrap(rig.right, "right")
        return RigHandle(rig, "virtual", note="virtual rig (test)")

    return opener


def _calibration(tmp_path) -> Path:
    from bctscan.sim import true_calibration, virtual_rig

    p = tmp_path / "calibration.json"
    true_calibration(virtual_rig("default", 0, scale=SCALE).world).save(p)
    return p


def _window(qtbot, settings, tmp_path, opener):
    from bctscan_ui.main_window import MainWindow

    settings.calibration = str(_calibration(tmp_path))
    win = MainWindow(settings, rig_opener=opener)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(
        lambda: win.rig_state is not None and win.calibration is not None, timeout=120000
    )
    win.login("nurse.kim", "kim-pass-1")
    _choose_patient(win)
    win.process = lambda: None  # the surface is not this test's business
    return win


def _capture(win, qtbot):
    qtbot.waitUntil(win.capture_page.capture_button.isEnabled, timeout=60000)
    win.capture()
    assert "capture" in win.jobs
    qtbot.waitUntil(lambda: "capture" not in win.jobs, timeout=180000)


class SettingsCamera:
    """A virtual camera that also takes the profile's settings, like a gphoto2 DSLR; the left one
    keeps its own shutter time (reads back 1/30 s when 1/60 s was asked)."""

    def __init__(self, inner, role: str) -> None:
        self.inner, self.role, self.asked = inner, role, []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def configure(self, settings):
        from bctscan.rig._settings import SettingResult, SettingsReport

        self.asked.append(settings)
        shutter = "1/30" if self.role == "left" else "1/60"
        results = [
            SettingResult("iso", "200", "iso", "200", "set"),
            SettingResult(
                "shutter",
                "1/60",
                "shutterspeed",
                shutter,
                "set" if shutter == "1/60" else "differs",
                "" if shutter == "1/60" else "shutter speed reads back 1/30 after setting 1/60",
            ),
        ]
        return SettingsReport(self.role, "virtual DSLR", self.inner.serial, results)


def test_app_capture_records_timing_and_exposure_per_camera(
    app, qtbot, settings, tmp_path, error_sink
):
    win = _window(qtbot, settings, tmp_path, _virtual_opener())
    _capture(win, qtbot)
    assert error_sink.shown == []
    shot = win.shot
    assert shot is not None and win.session.state == "qa"
    meta = json.loads((Path(shot.folder.path) / "capture.json").read_text())["meta"]
    trig = meta["trigger"]
    for role in ("left", "right"):
        assert trig["trigger_s"][role] > 0 and trig["file_s"][role] >= trig["trigger_s"][role]
        assert role in trig["lag_s"]
    assert trig["limit_s"] == win.handle.rig.profile.trigger.skew_limit_s
    assert meta["rig_qa"]["ok"] is True and meta["rig_qa"]["skew_s"] == trig["skew_s"]
    assert meta["camera_settings"] == {}  # the virtual cameras take no profile settings
    frames = json.loads((Path(shot.folder.path) / "capture.json").read_text())["frames"]
    for role in ("left", "right"):
        assert frames[role]["exposure_s"] == pytest.approx(1 / 60, rel=1e-3)
        assert frames[role]["iso"] == 200
    # the timing row is the library's verdict, against the profile's limit
    assert shot.qa.measures["timing"]["skew_s"] == trig["skew_s"]
    row = win.review_page.qa_rows["timing"]
    assert "fired together" in row.text() and row.property("level") == "ok"
    assert "settings" not in win.review_page.qa_rows
    assert not win.capture_page.settings_note.isVisible()  # nothing to set on the virtual rig


def test_settings_set_and_read_back_a_refused_one_is_a_warning(
    app, qtbot, settings, tmp_path, error_sink
):
    cams = {}

    def wrap(cam, role):
        cams[role] = SettingsCamera(cam, role)
        return cams[role]

    win = _window(qtbot, settings, tmp_path, _virtual_opener(wrap))
    # set and read back at the start of the visit's positioning, said on the screen
    qtbot.waitUntil(
        lambda: "settings" not in win.jobs and len(cams["left"].asked) == 1, timeout=60000
    )
    note = win.capture_page.settings_note
    assert note.isVisible() and note.property("level") == "warn"
    assert "left camera: shutter speed reads back 1/30" in note.text()
    _capture(win, qtbot)
    assert error_sink.shown == []
    profile = win.handle.rig.profile
    # and again for the capture, whose folder records what they took
    assert cams["left"].asked == [profile.settings_for("left")] * 2
    assert cams["right"].asked == [profile.settings_for("right")] * 2
    meta = json.loads((Path(win.shot.folder.path) / "capture.json").read_text())["meta"]
    assert meta["camera_settings"]["left"]["settings"]["shutter"]["status"] == "differs"
    assert meta["camera_settings"]["right"]["settings"]["shutter"]["value"] == "1/60"
    assert any("differ in" in w for w in meta["rig_qa"]["warnings"])
    row = win.review_page.qa_rows["settings"]
    assert row.property("level") == "warn"
    assert "left camera: shutter speed reads back 1/30" in row.text()
    assert "still processed" in row.text()
    # a warning, not a reason to retake: the checks still pass
    assert win.shot.qa.ok


class FailingCamera:
    """A virtual camera whose shot fails (after the other camera's has arrived)."""

    def __init__(self, inner, role: str) -> None:
        self.inner, self.role = inner, role

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def capture(self):
        from bctscan.errors import DeviceError

        raise DeviceError("right camera: the card is full")


def test_a_camera_failing_keeps_the_other_picture_and_says_where(
    app, qtbot, settings, tmp_path, error_sink
):
    def wrap(cam, role):
        return FailingCamera(cam, role) if role == "right" else cam

    win = _window(qtbot, settings, tmp_path, _virtual_opener(wrap))
    _capture(win, qtbot)
    assert win.session.state == "positioning" and win.shot is None
    assert len(error_sink.shown) == 1
    shown = error_sink.shown[0]
    words = f"{shown.what} {shown.todo}"
    assert "card is full" in words and ".incomplete" in words
    kept = [p for p in Path(settings.captures_dir).iterdir() if p.name.endswith(".incomplete")]
    assert len(kept) == 1 and any(f.name.startswith("left") for f in kept[0].iterdir())
    assert not [p for p in Path(settings.captures_dir).iterdir() if (p / "capture.json").exists()]
    assert win.capture_page.capture_button.isEnabled()
