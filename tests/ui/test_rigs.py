"""The app's rig: the library's ``open_rig(fallback="virtual")``, worded for the status bar."""

from __future__ import annotations

import sys


def test_no_profile_and_no_cameras_opens_the_virtual_rig_and_says_why(monkeypatch):
    import bctscan.rig._discover as discover
    from bctscan_ui.rigs import open_rig

    monkeypatch.setattr(discover, "_detect_cameras", lambda: [])
    handle = open_rig("", scene="default", scale=0.1)
    assert handle.kind == "virtual" and handle.ready
    assert handle.note == "no cameras connected: using the virtual rig (scene 'default')"


def test_a_dslr_profile_with_no_camera_on_usb_falls_back_and_names_the_profile(
    monkeypatch, tmp_path
):
    import bctscan.rig._discover as discover
    from bctscan.rig import CameraSpec, RigProfile
    from bctscan_ui.rigs import open_rig

    path = tmp_path / "clinic.json"
    RigProfile(
        name="clinic", kind="gphoto2", left=CameraSpec(serial="L1"), right=CameraSpec(serial="R1")
    ).save(path)
    monkeypatch.setattr(discover, "_detect_cameras", lambda: [])
    handle = open_rig(str(path), scale=0.1)
    assert handle.kind == "virtual"
    assert handle.note.endswith("instead of 'clinic'")


def test_the_virtual_rig_mirrors_slides_to_the_app_window():
    from bctscan.rig import RigProfile, render_slide
    from bctscan.rig import open_rig as open_devices

    class Screen:
        shown: list = []

        def show(self, slide):
            self.shown.append("slide")

        def black(self):
            self.shown.append("black")

        def white(self):
            self.shown.append("white")

    screen = Screen()
    rig = open_devices(RigProfile(kind="virtual"), screen, scale=0.1).rig
    rig.projector.show(render_slide(rig.profile.pattern))
    rig.projector.black()
    assert screen.shown == ["slide", "black"]
    assert rig.left.projector.slide is None  # the cameras see the scene's projector, also black


def test_the_rig_package_does_not_import_the_simulator():
    """``rig`` finds the virtual rig through its kind registry; importing it loads no ``sim``."""
    import subprocess

    code = "import sys, bctscan.rig; print('bctscan.sim' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
