"""``bctscan rig list/assign/check`` and ``bctscan capture`` on the real libgphoto2 stack.

Each command runs in a fresh interpreter with ``VCAMERADIR`` set (libgphoto2's virtual camera,
one body, serial ``0.1``). For a stereo capture the virtual port is listed twice and the second
connection reports serial ``VC-RIGHT`` through ``tests/rig/gp_fault_wrapper.py``; everything
else — opening, settings, trigger, download, the capture folder — is the real path.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

RIG_TESTS = Path(__file__).resolve().parents[1] / "rig"

#: Run before main(): list the virtual port twice; connections report VC-LEFT, VC-RIGHT in turn.
TWO_BODIES = """
import itertools
import gphoto2 as gp
import bctscan.rig._gphoto as g
from gp_fault_wrapper import FaultyCamera
_serials = itertools.cycle(["VC-LEFT", "VC-RIGHT"])
_real = g.GPhoto2Camera
class TwoBodies(_real):
    def __init__(self, port=None, name="camera", *, device=None):
        serial = next(_serials)
        delays = {DELAYS}.get(serial)
        super().__init__(port, name, device=FaultyCamera(gp.Camera(), serial=serial, delays=delays))
g.GPhoto2Camera = TwoBodies
g.list_cameras = lambda: [("Nikon DSC D750", "usb:001,001")] * 2
"""


def bctscan(args, vcam, tmp_path, *, prelude="", env_extra=None):
    env = dict(os.environ)
    env.pop("VCAMERADIR", None)
    if vcam is not None:
        env["VCAMERADIR"] = str(vcam)
    env["BCTSCAN_RIG"] = str(tmp_path / "rig.json")
    env["PYTHONPATH"] = os.pathsep.join([str(RIG_TESTS), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep
    )
    env.update(env_extra or {})
    code = (
        textwrap.dedent(prelude)
        + f"\nimport sys\nfrom bctscan.cli import main\nsys.exit(main({list(args)!r}))\n"
    )
    return subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=180,
    )


@pytest.fixture
def vcam(tmp_path):
    d = tmp_path / "vcam"
    d.mkdir()
    img = np.full((120, 160, 3), 80, np.uint8)
    img[:, ::8] = 250
    cv2.imwrite(str(d / "shot.jpg"), img)
    return d


def test_list_shows_model_serial_port_battery_card_and_settings(vcam, tmp_path):
    res = bctscan(["rig", "list"], vcam, tmp_path)
    assert res.returncode == 0, res.stderr
    first = res.stdout.splitlines()[0]
    assert first.startswith(
        "Nikon DSC D750  serial 0.1  on usb:001,001  (battery 50%, card 0.5 GB free"
    )
    assert "settings: shutter time 0.0100s, aperture f/2.8" in res.stdout
    assert "not settable over USB on this model: image format, ISO, white balance" in res.stdout
    js = bctscan(["rig", "list", "--json"], vcam, tmp_path)
    doc = json.loads(js.stdout)
    assert (
        doc["cameras"][0]["serial"] == "0.1"
        and doc["cameras"][0]["settings"]["aperture"] == "f/2.8"
    )


def test_list_with_no_camera_says_what_to_do(tmp_path):
    res = bctscan(["rig", "list"], None, tmp_path)
    assert res.returncode == 0
    assert "no camera found on USB: switch the cameras on, set their USB mode to PTP" in res.stdout


def test_assign_writes_the_serials_into_the_profile_and_keeps_the_rest(vcam, tmp_path):
    prof = tmp_path / "clinic.yaml"
    prof.write_text("name: room 2\nkind: gphoto2\ncamera_settings: {iso: 400}\nside: null\n")
    res = bctscan(
        [
            "rig",
            "assign",
            "--left",
            "0.1",
            "--right",
            "NIKON-2",
            "--offline",
            "--profile",
            str(prof),
        ],
        vcam,
        tmp_path,
    )
    assert res.returncode == 0, res.stderr
    assert f"updated {prof}: left 0.1, right NIKON-2" in res.stdout
    from bctscan.rig import RigProfile

    p = RigProfile.load(prof)
    assert (p.left.serial, p.right.serial, p.name, p.camera_settings.iso) == (
        "0.1",
        "NIKON-2",
        "room 2",
        400,
    )


def test_assign_checks_serials_against_usb_and_refuses_one_camera_twice(vcam, tmp_path):
    res = bctscan(["rig", "assign", "--left", "0.1", "--right", "NIKON-2"], vcam, tmp_path)
    assert res.returncode == 3
    assert (
        "no camera with serial right NIKON-2 on USB (found: 0.1 (Nikon DSC D750 on usb:001,001))"
        in res.stderr
    )
    res = bctscan(["rig", "assign", "--left", "0.1", "--right", "0.1"], vcam, tmp_path)
    assert res.returncode == 3
    assert "the same camera (serial 0.1) was given as left and right" in res.stderr
    assert not (tmp_path / "rig.json").exists(), "nothing written for a refused assignment"


def test_check_with_one_camera_is_not_ready_and_says_why(vcam, tmp_path):
    bctscan(["rig", "assign", "--left", "0.1", "--right", "NIKON-2", "--offline"], vcam, tmp_path)
    res = bctscan(["rig", "check"], vcam, tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("[ok]   Left camera: battery 50%")
    assert lines[1] == "[BAD]  Right camera: not found"
    assert "[BAD]  Calibration: none loaded" in lines
    assert lines[-1] == "NOT READY"
    doc = json.loads(bctscan(["rig", "check", "--json"], vcam, tmp_path).stdout)
    assert (
        doc["ready"] is False
        and {"key": "right", "level": "bad", "text": "Right camera: not found", "detail": ""}
        in doc["items"]
    )


def test_check_two_cameras_reads_and_compares_their_settings(vcam, tmp_path):
    bctscan(
        ["rig", "assign", "--left", "VC-LEFT", "--right", "VC-RIGHT", "--offline"], vcam, tmp_path
    )
    res = bctscan(
        ["rig", "check", "--json"], vcam, tmp_path, prelude=TWO_BODIES.replace("{DELAYS}", "{}")
    )
    doc = json.loads(res.stdout)
    levels = {i["key"]: i["level"] for i in doc["items"]}
    assert levels["left"] == levels["right"] == "ok"
    assert {
        "key": "settings",
        "level": "ok",
        "text": "Settings: both cameras alike",
        "detail": "",
    } in doc["items"]
    assert res.returncode == 1 and levels["calib"] == "bad", "ready only with a calibration"


def test_capture_writes_the_capture_folder_with_settings_and_timing(vcam, tmp_path):
    bctscan(
        ["rig", "assign", "--left", "VC-LEFT", "--right", "VC-RIGHT", "--offline"], vcam, tmp_path
    )
    out = tmp_path / "captures" / "20250101-120000"
    res = bctscan(
        ["capture", "-o", str(out), "--calibration-id", "cal-7"],
        vcam,
        tmp_path,
        prelude=TWO_BODIES.replace("{DELAYS}", "{}"),
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert (
        "left camera (Nikon DSC D750, serial VC-LEFT): set and read back shutter=0.0100s"
        not in res.stdout
    )
    assert (
        "left camera (Nikon DSC D750, serial VC-LEFT): set and read back aperture=f/8" in res.stdout
    )
    assert (
        "model lacks image_format, iso, white_balance, auto_power_off, image_review" in res.stdout
    )
    assert "QA ok: both cameras fired together" in res.stdout and f"wrote {out}" in res.stdout
    from bctscan.rig import CaptureFolder

    cap = CaptureFolder(out)
    assert cap.verify() == []
    assert sorted(p.name for p in out.iterdir()) == [
        "capture.json",
        "left.jpg",
        "rig.json",
        "right.jpg",
    ]
    assert (
        cap.meta["meta"]["calibration_id"] == "cal-7"
        and cap.meta["meta"]["app"] == "bctscan capture"
    )
    assert cap.profile().left.serial == "VC-LEFT"
    assert (out / "left.jpg").read_bytes() == (vcam / "shot.jpg").read_bytes()


def test_capture_with_too_much_skew_is_kept_but_fails_its_check(vcam, tmp_path):
    """The right body takes 0.2 s longer to report its file (as when it hunts for focus)."""
    bctscan(
        ["rig", "assign", "--left", "VC-LEFT", "--right", "VC-RIGHT", "--offline"], vcam, tmp_path
    )
    out = tmp_path / "cap"
    res = bctscan(
        ["capture", "-o", str(out), "--json"],
        vcam,
        tmp_path,
        prelude=TWO_BODIES.replace("{DELAYS}", "{'VC-RIGHT': {'capture': 0.2}}"),
    )
    assert res.returncode == 1, res.stdout + res.stderr
    doc = json.loads(res.stdout)
    assert doc["ok"] is False and doc["skew_s"] > 0.15 and doc["skew_limit_s"] == 0.05
    assert (
        doc["skew_message"].startswith("the cameras fired ")
        and "manual focus" in doc["skew_message"]
    )
    assert doc["failures"] == [doc["skew_message"]]
    from bctscan.rig import CaptureFolder

    cap = CaptureFolder(out)
    assert cap.meta["meta"]["rig_qa"]["ok"] is False and cap.skew_s > 0.15


def test_capture_with_one_camera_writes_nothing(vcam, tmp_path):
    bctscan(["rig", "assign", "--left", "0.1", "--right", "NIKON-2", "--offline"], vcam, tmp_path)
    out = tmp_path / "cap"
    res = bctscan(["capture", "-o", str(out)], vcam, tmp_path)
    assert res.returncode == 3
    assert res.stderr.startswith("bctscan capture: error: cannot capture: only one camera found")
    assert not out.exists()


def test_preview_of_a_body_without_live_view(vcam, tmp_path):
    res = bctscan(["rig", "preview", "-o", str(tmp_path / "p.jpg")], vcam, tmp_path)
    assert res.returncode == 3
    assert "this model has no live preview" in res.stderr
    assert not (tmp_path / "p.jpg").exists()


def test_capture_on_the_virtual_rig_writes_what_the_app_writes(tmp_path):
    """The virtual rig's capture carries its ground truth (as the app's capture does) and the
    app's metadata keys, plus the rig checks."""
    prof = tmp_path / "virtual.json"
    prof.write_text(json.dumps({"name": "virtual", "kind": "virtual"}))
    out = tmp_path / "vcap"
    res = bctscan(
        ["capture", "--rig", str(prof), "-o", str(out), "--scale", "0.25"], None, tmp_path
    )
    assert res.returncode == 0, res.stdout + res.stderr
    from bctscan.rig import CaptureFolder

    cap = CaptureFolder(out)
    assert cap.verify() == []
    assert sorted(p.name for p in out.iterdir()) == [
        "capture.json",
        "left.jpg",
        "rig.json",
        "right.jpg",
        "side.jpg",
        "truth",
    ]
    assert sorted(cap.meta["extra_files"]) == ["truth/mesh.ply", "truth/truth.npz"]
    assert {"calibration_id", "visit_id", "app", "rig_qa", "trigger"} <= set(cap.meta["meta"])
    assert cap.read("left").shape == (500, 752)
    # with that rig's calibration every light is green: ready, exit 0
    from bctscan.sim import true_calibration

    true_calibration(cap).save(tmp_path / "cal.json")
    res = bctscan(
        [
            "rig",
            "check",
            "--profile",
            str(prof),
            "--calibration",
            str(tmp_path / "cal.json"),
            "--scale",
            "0.25",
        ],
        None,
        tmp_path,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert (
        res.stdout.splitlines()[-1] == "ready"
        and "[BAD]" not in res.stdout
        and "[warn]" not in res.stdout
    )
