"""The gphoto2 DSLR driver against libgphoto2's own virtual USB camera.

The python-gphoto2 wheel ships that camera; it appears only when ``VCAMERADIR`` is set
before gphoto2 is first imported, so these tests run in a fresh interpreter each.
"""

import json
import os
import subprocess
import sys
import textwrap

import cv2
import numpy as np
import pytest


def _run(vcam_dir, code):
    env = dict(os.environ, VCAMERADIR=str(vcam_dir))
    res = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        capture_output=True,
        check=False,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.fixture
def vcam_dir(tmp_path):
    d = tmp_path / "vcam"
    d.mkdir()
    img = np.zeros((120, 160, 3), np.uint8)
    img[:, ::8] = 255
    cv2.imwrite(str(d / "shot.jpg"), img)
    return d


def test_virtual_dslr_is_found_and_captures_the_file_it_holds(vcam_dir):
    out = _run(
        vcam_dir,
        """
        import json, hashlib
        from bctscan.rig import GPhoto2Camera, list_cameras
        cams = list_cameras()
        cam = GPhoto2Camera(name="left")
        frame = cam.capture()
        st = cam.status()
        print(json.dumps({"cams": cams, "suffix": frame.suffix, "n": len(frame.data),
                          "sha": hashlib.sha256(frame.data).hexdigest(), "serial": frame.serial,
                          "exposure": frame.exposure_s, "battery": st.battery_percent,
                          "free": st.card_free_mb, "shape": list(frame.decode().shape)}))
    """,
    )
    import hashlib

    assert len(out["cams"]) == 1 and out["cams"][0][1].startswith("usb:")
    assert out["suffix"] == ".jpg"
    assert out["sha"] == hashlib.sha256((vcam_dir / "shot.jpg").read_bytes()).hexdigest()
    assert out["shape"] == [120, 160]
    assert out["battery"] == 50 and out["free"] > 0
    assert out["exposure"] == pytest.approx(0.01)


def test_rig_pairs_a_dslr_with_a_second_camera(vcam_dir, tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    cv2.imwrite(str(other / "right.jpg"), np.full((120, 160), 90, np.uint8))
    out = _run(
        vcam_dir,
        f"""
        import json
        from bctscan.rig import Rig, RigProfile, FolderCamera, NullProjector
        from bctscan.rig import GPhoto2Camera
        rig = Rig(RigProfile(kind="gphoto2"), GPhoto2Camera(name="left"),
                  FolderCamera({str(other)!r}, name="right"), NullProjector())
        shot = rig.capture()
        print(json.dumps({{"skew": shot.skew_s, "left": shot.left.serial,
                          "right": shot.right.serial, "slide": rig.projector.last.shape}}))
    """,
    )
    assert out["skew"] < 1.0
    assert out["right"] == "replay:right"
    assert out["slide"] == [1080, 1920]


def test_missing_camera_is_a_plain_device_error(tmp_path):
    empty = tmp_path / "none"
    out = _run(
        empty,
        """
        import json
        from bctscan.errors import DeviceError
        from bctscan.rig import GPhoto2Camera, list_cameras
        try:
            GPhoto2Camera(port="usb:999,999", name="left")
            msg = None
        except DeviceError as exc:
            msg = str(exc)
        print(json.dumps({"msg": msg}))
    """,
    )
    assert out["msg"] and "left camera" in out["msg"] and "switched on" in out["msg"]


def test_open_rig_with_one_dslr_reports_the_missing_one(vcam_dir):
    """One camera on USB (the virtual DSLR): the rig opens with right missing, in plain words."""
    out = _run(
        vcam_dir,
        """
        import json
        from bctscan.rig import RigProfile, open_rig, CameraSpec
        rep = open_rig(RigProfile(kind="gphoto2", left=CameraSpec(serial="0.1"),
                                  right=CameraSpec(serial="NIKON-123")))
        print(json.dumps({"missing": rep.rig.missing(), "notes": rep.notes,
                          "left": rep.rig.left.name if rep.rig.left else None}))
    """,
    )
    assert out["left"] == "left"
    assert "right camera not connected" in out["missing"]
    assert "projector not available" in out["missing"]
    assert any("NIKON-123" in n for n in out["notes"])
