"""The projector window: its screen remembered by name, unplugged and plugged back, black
between shots, and the settings' "Show slide" test.

Xvfb has one screen; a second (the laptop panel beside the projector) is stood in for by a
plain object where the projector code lists the screens (``bctscan_ui.projector._screens``),
and unplugging by Qt's own ``screenRemoved`` / ``screenAdded`` signals.
"""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QRect

pytestmark = pytest.mark.gui


class Panel:
    """A stand-in laptop panel (the operator's screen)."""

    def name(self) -> str:
        return "eDP-1"

    def geometry(self) -> QRect:
        return QRect(0, 0, 1600, 900)

    def availableGeometry(self) -> QRect:
        return QRect(0, 0, 1600, 870)


@pytest.fixture
def two_screens(app, monkeypatch):
    """The panel first, Xvfb's real screen second (the projector); ``plug(False)`` unplugs it."""
    from PySide6.QtGui import QGuiApplication

    import bctscan_ui.projector as projector

    real = QGuiApplication.screens()[0]
    state = {"plugged": True}
    monkeypatch.setattr(
        projector, "_screens", lambda: [Panel(), real] if state["plugged"] else [Panel()]
    )

    def plug(on: bool) -> None:
        state["plugged"] = on
        (app.screenAdded if on else app.screenRemoved).emit(real)

    return real, plug


def _slide():
    from bctscan.rig import StripePattern, render_slide

    return render_slide(StripePattern(width=640, height=360))


def _pixel(proj) -> int:
    return proj.window.image.pixelColor(0, 0).value()


def test_the_named_screen_is_used_whatever_its_position(two_screens, qtbot):
    from bctscan_ui.projector import QtProjector
    from bctscan_ui.settings import Settings

    real, _ = two_screens
    Settings().projector_screen_name = real.name()
    proj = QtProjector(0)  # index 0 is the panel now; the remembered name wins
    assert proj.screen_name == real.name()
    assert proj.screen() is real and not proj.single_screen
    proj.show(_slide())
    assert proj.window.isVisible() and proj.window.isFullScreen()
    assert proj.window.geometry() == real.geometry()
    assert "screen 2" in proj.note
    proj.close()


def test_unplugged_projector_falls_back_to_a_window_and_says_so(two_screens, qtbot):
    from bctscan_ui.projector import QtProjector

    real, plug = two_screens
    proj = QtProjector(-1, screen_name=real.name())
    slide = _slide()
    proj.show(slide)
    assert proj.window.isFullScreen()
    with qtbot.waitSignal(proj.screen_lost, timeout=2000) as lost:
        plug(False)
    assert proj.lost and proj.single_screen
    assert "not connected" in lost.args[0] and real.name() in lost.args[0]
    assert "plug the projector back in" in proj.note
    # the slide stays up, in a window on the panel, not full screen on a screen that is gone
    assert proj.window.isVisible() and not proj.window.isFullScreen()
    assert proj.window.image.width() == 640
    proj.show(slide)  # a capture while it is unplugged: no crash, still in the window
    assert proj.window.isVisible() and proj.last is not None
    with qtbot.waitSignal(proj.screen_back, timeout=2000):
        plug(True)
    assert not proj.lost and proj.window.isFullScreen()
    proj.close()


def test_black_between_shots_on_the_projector_screen(two_screens, qtbot):
    from bctscan_ui.projector import QtProjector

    real, _ = two_screens
    proj = QtProjector(-1, screen_name=real.name())
    proj.hide()  # nothing shown yet: nothing to black out
    assert not proj.window.isVisible()
    proj.show(_slide())
    assert proj.window.image.width() == 640
    proj.hide()  # after the shot: black, never the desktop projected on the patient
    assert proj.window.isVisible() and proj.window.isFullScreen()
    assert _pixel(proj) == 0 and proj.window.image.width() == 16
    proj.close()
    assert not proj.window.isVisible()


def test_with_one_screen_hiding_closes_the_slide_window(app, qtbot):
    from bctscan_ui.projector import QtProjector

    proj = QtProjector(-1, screen_name="")
    proj.show(_slide())
    assert proj.window.isVisible() and "only one screen" in proj.note
    proj.hide()
    assert not proj.window.isVisible()
    proj.close()


def test_settings_remember_the_projector_screen_by_name(app, qtbot):
    from PySide6.QtGui import QGuiApplication

    from bctscan_ui.settings import Settings
    from bctscan_ui.settings_dialog import SettingsDialog

    real = QGuiApplication.screens()[0]
    s = Settings()
    dlg = SettingsDialog(s)
    qtbot.addWidget(dlg)
    k = next(i for i in range(dlg.screen.count()) if dlg.screen.itemData(i)[1] == real.name())
    dlg.screen.setCurrentIndex(k)
    dlg.accept()
    again = Settings()
    assert (again.projector_screen_name, again.projector_screen) == (real.name(), 0)
    # a remembered projector that is not plugged in now is listed, chosen, and kept on save
    again.projector_screen_name = "HDMI-2"
    dlg = SettingsDialog(again)
    qtbot.addWidget(dlg)
    assert dlg.screen.currentText() == "HDMI-2 (not connected)"
    dlg.accept()
    assert Settings().projector_screen_name == "HDMI-2"
    # and the app's projector, built from the settings, knows it is missing
    from bctscan_ui.projector import QtProjector

    proj = QtProjector(Settings().projector_screen)
    assert proj.screen_name == "HDMI-2" and proj.lost
    proj.show(_slide())
    assert proj.window.isVisible() and "HDMI-2 is not connected" in proj.note
    proj.close()


def test_show_slide_button_shows_the_profile_slide_on_the_chosen_screen(app, qtbot, tmp_path):
    from bctscan.rig import RigProfile, StripePattern
    from bctscan_ui.settings import Settings
    from bctscan_ui.settings_dialog import SettingsDialog

    profile = RigProfile(pattern=StripePattern(width=800, height=600, period_px=16))
    profile.save(tmp_path / "rig.json")
    s = Settings()
    s.rig_profile = str(tmp_path / "rig.json")
    dlg = SettingsDialog(s)
    qtbot.addWidget(dlg)
    dlg.show_slide.click()
    proj = dlg._projector
    assert proj is not None and proj.window.isVisible()
    img = proj.window.image
    assert (img.width(), img.height()) == (800, 600)
    row = np.array([img.pixelColor(c, 300).value() for c in range(0, 800)])
    assert set(np.unique(row)) == {0, 255}  # the stripes, black and white
    assert dlg.show_slide.text() == "Hide slide" and "only one screen" in dlg.slide_note.text()
    dlg.show_slide.click()
    assert dlg._projector is None and not proj.window.isVisible()
    dlg.show_slide.click()
    window = dlg._projector.window
    dlg.reject()  # closing the dialog takes the test slide down
    assert not window.isVisible()
