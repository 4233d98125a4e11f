"""Every rig fault a clinic meets, each a clear message, nothing half-written, what arrived kept.

"No camera" and "one camera" are the real libgphoto2 stack as it is (no virtual camera, or
its one body). The others are injected at the boundary the virtual camera cannot reach: the
``gp_fault_wrapper.FaultyCamera`` raises ``gphoto2.GPhoto2Error`` with libgphoto2's real
result codes from the named call, each test's docstring names the code.
"""

import json

from bctscan.rig._capture_folder import INCOMPLETE_NOTE


def _incomplete(tmp_path, name="c"):
    return tmp_path / f"{name}.incomplete"


def _assert_left_kept(tmp_path, vcam, out, problem_word):
    """The capture folder does not exist; the left picture is kept, exactly, beside it."""
    import hashlib

    assert not (tmp_path / "c").exists(), "no capture folder for a failed pair"
    kept = _incomplete(tmp_path)
    assert kept.is_dir() and str(kept) in out["error"]
    assert sorted(p.name for p in kept.iterdir()) == [INCOMPLETE_NOTE, "left.jpg"]
    vcam_shas = {hashlib.sha256(p.read_bytes()).hexdigest() for p in vcam.iterdir()}
    assert hashlib.sha256((kept / "left.jpg").read_bytes()).hexdigest() in vcam_shas
    note = json.loads((kept / INCOMPLETE_NOTE).read_text())
    assert note["capture_was_to_be"] == str(tmp_path / "c")
    assert any(problem_word in p for p in note["problems"])
    assert not any(n.endswith(".partial") for n in out["parent"]), "no temporary folder left behind"


def test_no_camera_on_usb(tmp_path, gp_prelude, run_gphoto):
    """The real stack with no camera at all (no virtual camera): autodetect finds nothing."""
    out = run_gphoto(
        None,
        gp_prelude
        + f"""
        from bctscan.rig import open_rig
        from bctscan.rig._inventory import inventory
        cams, notes = inventory()
        rep = open_rig(profile(), NullProjector())
        out(cams=len(cams), notes=notes, **shoot(rep.rig, {str(tmp_path / "c")!r}))
    """,
    )
    assert out["cams"] == 0 and "no camera found on USB" in out["notes"][0]
    assert not out["ok"] and out["exit_code"] == 3
    assert out["error"].startswith("cannot capture: no camera found: switch both cameras on")
    assert "bctscan rig list" in out["error"]
    assert list(tmp_path.iterdir()) == []


def test_one_camera_only(vcam, tmp_path, gp_prelude, run_gphoto):
    """The real stack with its one virtual body, a profile naming two serials."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        from bctscan.rig import open_rig
        prof = RigProfile(kind="gphoto2", left=CameraSpec(serial="0.1"),
                          right=CameraSpec(serial="D70S-2"), side=None)
        rep = open_rig(prof, NullProjector())
        out(**shoot(rep.rig, {str(tmp_path / "c")!r}))
    """,
    )
    assert not out["ok"] and out["exit_code"] == 3
    assert "only one camera found (the left camera, Nikon DSC D750 serial 0.1)" in out["error"]
    assert "the right camera (serial D70S-2 in the rig profile) is missing" in out["error"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vcam"]


def test_same_camera_twice_in_the_profile(tmp_path, run_gphoto):
    """A profile naming one serial for left and right is refused when it is read."""
    p = tmp_path / "rig.json"
    p.write_text(
        json.dumps(
            {"kind": "gphoto2", "left": {"serial": "3012345"}, "right": {"serial": "3012345"}}
        )
    )
    from bctscan.errors import InputError
    from bctscan.rig import RigProfile

    try:
        RigProfile.load(p)
        raise AssertionError("not refused")
    except InputError as exc:
        msg = str(exc)
    assert str(p) in msg and "the left and right cameras have the same serial '3012345'" in msg
    assert InputError("x").exit_code == 3


def test_camera_busy(vcam, tmp_path, gp_prelude, run_gphoto):
    """GP_ERROR_CAMERA_BUSY (-110) from every capture of the right camera: retried, then told."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig, lw, rw = pair(right_faults={{"capture": [gp.GP_ERROR_CAMERA_BUSY]}})
        r = shoot(rig, {str(tmp_path / "c")!r})
        out(**r, tries=rw.calls.get("capture", 0), parent=listing({str(tmp_path)!r}))
    """,
    )
    assert not out["ok"] and out["kind"] is None and out["exit_code"] == 3
    assert out["error"].startswith(
        "right camera (Nikon DSC D750) could not take a picture (I/O in progress, "
        "gphoto2 error -110): it is busy"
    )
    assert "close the camera's menu" in out["error"]
    assert out["tries"] == 4, "three retries half a second apart before giving up"
    _assert_left_kept(tmp_path, vcam, out, "busy")


def test_camera_busy_once_is_retried_and_the_capture_succeeds(
    vcam, tmp_path, gp_prelude, run_gphoto
):
    """GP_ERROR_CAMERA_BUSY (-110) from the first capture only (still saving the last picture)."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig, lw, rw = pair(right_faults={{"capture": [gp.GP_ERROR_CAMERA_BUSY, None]}})
        out(**shoot(rig, {str(tmp_path / "c")!r}), tries=rw.calls["capture"])
    """,
    )
    assert out["ok"] and out["tries"] == 2
    assert (tmp_path / "c" / "right.jpg").is_file()


def test_card_full(vcam, tmp_path, gp_prelude, run_gphoto):
    """GP_ERROR_NO_SPACE (-115) from the right camera's capture."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig, lw, rw = pair(right_faults={{"capture": [gp.GP_ERROR_NO_SPACE]}})
        out(**shoot(rig, {str(tmp_path / "c")!r}), parent=listing({str(tmp_path)!r}))
    """,
    )
    assert not out["ok"] and out["exit_code"] == 3
    assert (
        "right camera (Nikon DSC D750) could not take a picture (Not enough free space"
        in out["error"]
    )
    assert "its memory card is full: copy the pictures off and format the card" in out["error"]
    _assert_left_kept(tmp_path, vcam, out, "memory card is full")


def test_battery_low(vcam, tmp_path, gp_prelude, run_gphoto):
    """The right camera reports 4 % battery: nothing is triggered; the status light is red."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        from bctscan.rig._check import camera_item
        rig, lw, rw = pair(right_battery="4%")
        r = shoot(rig, {str(tmp_path / "c")!r})
        item, todo = camera_item("right", "Right camera", rig.right)
        out(**r, shots=lw.calls.get("capture", 0) + rw.calls.get("capture", 0), level=item.level,
            todo=todo)
    """,
    )
    assert not out["ok"] and out["kind"] == "battery" and out["exit_code"] == 3
    assert out["error"] == (
        "right camera battery is nearly empty (4%): put in a charged battery (or the mains "
        "adapter) before capturing; nothing was taken"
    )
    assert out["shots"] == 0
    assert out["level"] == "bad" and "nearly empty (4%)" in out["todo"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vcam"]


def test_cable_pulled_mid_capture(vcam, tmp_path, gp_prelude, run_gphoto):
    """GP_ERROR_IO_USB_FIND (-52) from the right camera's capture: the device left the bus."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig, lw, rw = pair(right_faults={{"capture": [gp.GP_ERROR_IO_USB_FIND]}})
        out(**shoot(rig, {str(tmp_path / "c")!r}), parent=listing({str(tmp_path)!r}))
    """,
    )
    assert not out["ok"] and out["exit_code"] == 3
    assert (
        "right camera (Nikon DSC D750) could not take a picture (Could not find the requested "
        "device" in out["error"]
    )
    assert (
        "the connection was lost (USB cable pulled" in out["error"]
        and "plug the cable back in" in out["error"]
    )
    _assert_left_kept(tmp_path, vcam, out, "connection was lost")


def test_download_failing_half_way(vcam, tmp_path, gp_prelude, run_gphoto):
    """GP_ERROR_IO (-7) from the right camera's file_get, after the shutter fired."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig, lw, rw = pair(right_faults={{"file_get": [gp.GP_ERROR_IO]}})
        out(**shoot(rig, {str(tmp_path / "c")!r}), parent=listing({str(tmp_path)!r}),
            fired=rw.calls.get("capture", 0))
    """,
    )
    assert not out["ok"] and out["fired"] == 1
    assert (
        "right camera (Nikon DSC D750) could not download the picture (I/O problem, gphoto2 error "
        "-7)" in out["error"]
    )
    assert "the picture may still be on the camera as /store_00010001/DCIM/" in out["error"]
    _assert_left_kept(tmp_path, vcam, out, "download")


def test_camera_answering_slowly(vcam, tmp_path, gp_prelude, run_gphoto):
    """GP_ERROR_TIMEOUT (-10) from every call, each after 0.2 s: first on opening, then on a
    camera that starts timing out once open (status bar and capture)."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        from bctscan.rig._check import camera_item
        from bctscan.rig._faults import CameraFault
        t0 = time.monotonic()
        try:
            faulty = FaultyCamera(gp.Camera(), {{"*": [gp.GP_ERROR_TIMEOUT]}}, delay_s=0.2)
            GPhoto2Camera(name="left", device=faulty)
            opened = None
        except CameraFault as exc:
            opened = str(exc)
        rig, lw, rw = pair()
        rw._faults = {{"*": [gp.GP_ERROR_TIMEOUT]}}
        rw._delay_s = 0.2
        item, todo = camera_item("right", "Right camera", rig.right)
        r = shoot(rig, {str(tmp_path / "c")!r})
        out(**r, opened=opened, level=item.level, text=item.text, todo=todo,
            took=time.monotonic() - t0)
    """,
    )
    assert out["opened"].startswith(
        "left camera could not be reached (Timeout reading from or writing to the "
        "port, gphoto2 error -10): it answers too slowly"
    )
    assert out["level"] == "bad" and out["text"] == "Right camera: not responding"
    assert "answers too slowly" in out["todo"]
    assert not out["ok"] and out["kind"] == "timeout"
    assert out["error"].startswith(
        "right camera (Nikon DSC D750) could not report its settings (Timeout"
    )
    assert "plug it straight into the computer rather than a hub" in out["error"]
    assert out["took"] < 15, "time-outs are not retried without end"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vcam"]


def test_camera_that_hangs_without_answering(vcam, tmp_path, gp_prelude, run_gphoto):
    """A call that never returns (no libgphoto2 error at all): the wall-clock limit of the
    profile's capture_timeout_s gives up on it, names the camera, and nothing is written."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        from bctscan.rig import TriggerSpec
        rig, lw, rw = pair(prof=profile(trigger=TriggerSpec(capture_timeout_s=1.0)))
        rw._delays = {{"get_config": 30.0}}
        t0 = time.monotonic()
        r = shoot(rig, {str(tmp_path / "c")!r})
        out(**r, took=time.monotonic() - t0)
        sys.stdout.flush()
        os._exit(0)  # the hung call is still sleeping in its thread
    """,
    )
    assert not out["ok"] and out["kind"] == "timeout" and out["exit_code"] == 3
    assert out["error"] == (
        "right camera did not take its settings within 1 s (it hangs on USB): switch it "
        "off and on, plug it straight into the computer, then try again"
    )
    assert out["took"] < 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vcam"]


def test_live_view_interrupted_is_a_fault_not_a_missing_feature(vcam, gp_prelude, run_gphoto):
    """GP_ERROR_IO_USB_FIND (-52) from capture_preview: the body is gone, not without live view."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + """
        from bctscan.rig._faults import CameraFault
        cam = GPhoto2Camera(name="left", device=FaultyCamera(
            gp.Camera(), {"capture_preview": [gp.GP_ERROR_IO_USB_FIND]}))
        try:
            cam.preview()
            msg = None
        except CameraFault as exc:
            msg, kind = str(exc), exc.kind
        out(msg=msg, kind=kind, still=cam.has_live_preview)
    """,
    )
    assert out["kind"] == "disconnected" and "could not show its live view" in out["msg"]
    assert out["still"] is True, "live view is tried again once the camera is back"


def test_disk_full_while_writing_keeps_both_pictures(vcam, tmp_path, gp_prelude, run_gphoto):
    """Both cameras delivered, then writing the capture folder fails (ENOSPC from the disk)."""
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        import errno
        import bctscan.rig._capture as c
        def full(*a, **k):
            raise OSError(errno.ENOSPC, "No space left on device")
        c.write_capture = full
        rig, lw, rw = pair()
        out(**shoot(rig, {str(tmp_path / "c")!r}))
    """,
    )
    assert not out["ok"] and out["exit_code"] == 3
    assert out["error"].startswith(
        f"capture folder {tmp_path / 'c'} could not be written (No space left on device)"
    )
    kept = _incomplete(tmp_path)
    assert f"the pictures are kept in {kept}" in out["error"]
    assert sorted(p.name for p in kept.iterdir()) == [INCOMPLETE_NOTE, "left.jpg", "right.jpg"]
    assert not (tmp_path / "c").exists()
