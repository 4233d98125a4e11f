"""Rig.capture: one trigger for both cameras, skew measured, failures named."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from bctscan.errors import DeviceError
from bctscan.io import encode_image
from bctscan.rig import (
    CameraStatus,
    FolderCamera,
    Frame,
    NullProjector,
    Rig,
    RigProfile,
    render_slide,
)


@pytest.fixture
def cams(tmp_path):
    for side in ("left", "right", "side"):
        for i in range(2):
            img = np.full((6, 6), 10 * i + (side == "right"), np.uint8)
            (tmp_path / f"{side}{i}.png").write_bytes(encode_image(img, ".png"))
    return {s: FolderCamera(tmp_path, f"{s}*", name=s) for s in ("left", "right", "side")}


class _Recorder:
    """Wraps a camera and records when capture() was entered."""

    def __init__(self, cam, delay=0.0):
        self.cam, self.delay, self.entered = cam, delay, []
        self.name = cam.name

    def capture(self):
        self.entered.append(time.perf_counter())
        time.sleep(self.delay)
        return self.cam.capture()

    def status(self):
        return self.cam.status()

    def preview(self):
        return None


class _Broken:
    name = "broken"

    def capture(self):
        raise OSError("USB cable unplugged")

    def status(self):
        return CameraStatus(False)

    def preview(self):
        return None


class _Hung(_Broken):
    def __init__(self):
        self.release = threading.Event()

    def capture(self):
        self.release.wait(5)
        raise OSError("released")


def test_capture_triggers_both_cameras_and_reports_skew(cams):
    proj = NullProjector()
    rig = Rig(RigProfile(), cams["left"], cams["right"], proj, side=cams["side"])
    shot = rig.capture()
    assert rig.missing() == []
    assert proj.last is not None and proj.last.shape == render_slide(RigProfile().pattern).shape
    assert shot.left.serial == "replay:left" and shot.right.serial == "replay:right"
    assert shot.left.decode()[0, 0] == 0 and shot.right.decode()[0, 0] == 1
    assert shot.side is not None and shot.side.serial == "replay:side"
    assert shot.skew_s == pytest.approx(abs(shot.left.timestamp - shot.right.timestamp))
    assert 0 <= shot.skew_s < 0.25
    shot2 = rig.capture()
    assert shot2.left.decode()[0, 0] == 10


def test_both_triggers_are_released_together(cams):
    """Two slow cameras: triggered in parallel, not one after the other."""
    left, right = _Recorder(cams["left"], delay=0.4), _Recorder(cams["right"], delay=0.4)
    rig = Rig(RigProfile(), left, right, NullProjector())
    t0 = time.perf_counter()
    rig.capture()
    assert time.perf_counter() - t0 < 0.75, "sequential triggering would take >= 0.8 s"
    assert abs(left.entered[0] - right.entered[0]) < 0.2


def test_skew_is_measured_not_assumed(cams):
    rig = Rig(RigProfile(), cams["left"], _Recorder(cams["right"], delay=0.2), NullProjector())
    shot = rig.capture()
    assert shot.skew_s > 0.15


def test_given_slide_is_shown(cams):
    proj = NullProjector()
    slide = np.zeros((10, 10), np.uint8)
    Rig(RigProfile(), cams["left"], cams["right"], proj).capture(slide)
    assert proj.last is slide


@pytest.mark.parametrize(
    "missing, words",
    [
        ("left", "left camera not connected"),
        ("right", "right camera not connected"),
        ("projector", "projector not available"),
    ],
)
def test_missing_device_is_named(cams, missing, words):
    devs = {"left": cams["left"], "right": cams["right"], "projector": NullProjector()}
    devs[missing] = None
    rig = Rig(RigProfile(), devs["left"], devs["right"], devs["projector"])
    assert rig.missing() == [words]
    with pytest.raises(DeviceError, match=f"cannot capture: {words}"):
        rig.capture()


def test_failing_camera_is_named(cams):
    rig = Rig(RigProfile(), cams["left"], _Broken(), NullProjector())
    with pytest.raises(DeviceError, match="right camera failed to capture: USB cable unplugged"):
        rig.capture()
    rig = Rig(RigProfile(), _Broken(), cams["right"], NullProjector())
    with pytest.raises(DeviceError, match="left camera failed to capture"):
        rig.capture()


def test_exhausted_replay_camera_is_named(cams):
    rig = Rig(RigProfile(), cams["left"], cams["right"], NullProjector())
    rig.capture()
    rig.capture()
    with pytest.raises(
        DeviceError, match="left camera failed to capture: replay camera left: no more images"
    ):
        rig.capture()


def test_failing_side_camera_is_named(cams):
    rig = Rig(RigProfile(), cams["left"], cams["right"], NullProjector(), side=_Broken())
    with pytest.raises(DeviceError, match="side camera failed to capture: USB cable unplugged"):
        rig.capture()


def test_hung_camera_times_out_with_its_name(cams):
    hung = _Hung()
    rig = Rig(RigProfile(), cams["left"], hung, NullProjector(), capture_timeout_s=0.3)
    t0 = time.perf_counter()
    with pytest.raises(DeviceError, match="right camera did not deliver a frame within 0.3 s"):
        rig.capture()
    assert time.perf_counter() - t0 < 2
    hung.release.set()


def test_failing_projector_is_a_device_error(cams):
    class BadProjector(NullProjector):
        def show(self, slide):
            raise RuntimeError("no HDMI signal")

    rig = Rig(RigProfile(), cams["left"], cams["right"], BadProjector())
    with pytest.raises(DeviceError, match="projector failed to show the slide: no HDMI signal"):
        rig.capture()


def test_frame_decode_error_names_camera():
    f = Frame(data=b"garbage", suffix=".jpg", timestamp=0.0, serial="SN1")
    with pytest.raises(Exception, match="frame from camera SN1 is not a decodable image"):
        f.decode()
