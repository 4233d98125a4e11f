"""The DSLR path end to end on the real libgphoto2 stack, through its virtual USB camera.

libgphoto2's virtual camera offers one body on port ``usb:001,001``; a second
``gphoto2.Camera`` opened on that port is a second, independent connection to the same
emulated body (same serial ``0.1``). The stereo tests open it twice and have the
``gp_fault_wrapper`` report another serial for one of them: two real gphoto2 connections,
each capturing and downloading its own file, the rest of the stack untouched.
"""

import hashlib
import json
import stat


def _shas(folder):
    return {hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()}


def test_settings_are_set_and_read_back_and_a_missing_one_is_named(vcam, gp_prelude, run_gphoto):
    out = run_gphoto(
        vcam,
        gp_prelude
        + """
        from bctscan.rig import CameraSettings
        cam = GPhoto2Camera(name="left")
        before = cam.read_settings().as_dict()["settings"]
        rep = cam.configure(CameraSettings(shutter="1/20", aperture=5.6, capture_target="card"))
        again = cam.read_settings()
        out(before=before, after=rep.as_dict()["settings"], problems=rep.problems(),
            lacking=rep.lacking(), again={r.setting: r.value for r in again.results})
    """,
    )
    before, after = out["before"], out["after"]
    assert before["shutter"]["value"] == "0.0100s" and before["shutter"]["status"] == "kept"
    assert after["shutter"] == {
        "wanted": "1/20",
        "widget": "shutterspeed",
        "value": "0.0500s",
        "status": "set",
        "note": "",
    }
    assert after["aperture"]["value"] == "f/5.6" and after["aperture"]["status"] == "set"
    assert after["focus"]["widget"] == "autofocus" and after["focus"]["value"] == "Off"
    assert after["capture_target"]["value"] == "Memory card"
    # the virtual body has no ISO, white balance, image format, auto power off or review widget
    assert set(out["lacking"]) == {
        "iso",
        "white_balance",
        "image_format",
        "auto_power_off",
        "image_review",
    }
    assert (
        after["iso"]["status"] == "missing"
        and "has no ISO setting over USB" in after["iso"]["note"]
    )
    assert "set it to 200 on the camera itself" in after["iso"]["note"]
    assert out["problems"] == [], "a setting the model lacks is reported, not a problem to fix"
    # asked again later (the emulated body forgets its settings when the connection closes)
    assert out["again"]["shutter"] == "0.0500s" and out["again"]["aperture"] == "f/5.6"


def test_a_value_the_camera_does_not_offer_is_reported_with_its_choices(
    vcam, gp_prelude, run_gphoto
):
    out = run_gphoto(
        vcam,
        gp_prelude
        + """
        from bctscan.rig import CameraSettings
        cam = GPhoto2Camera(name="left")
        rep = cam.configure(CameraSettings(shutter="1/3", aperture=1.4))
        out(s=rep.as_dict()["settings"], problems=rep.problems())
    """,
    )
    sh = out["s"]["shutter"]
    assert sh["status"] == "no-match" and sh["value"] == "0.0100s", "left as it was"
    assert "1/3 is not offered" in sh["note"] and "0.0500s" in sh["note"]
    assert out["s"]["aperture"]["status"] == "no-match"
    assert any(p.startswith("left camera: shutter time 1/3") for p in out["problems"])


def test_raw_is_refused_without_the_raw_extra_before_the_camera_is_touched(
    vcam, gp_prelude, run_gphoto
):
    out = run_gphoto(
        vcam,
        gp_prelude
        + """
        sys.modules["rawpy"] = None  # as if bctscan[raw] were not installed
        from bctscan.rig import CameraSettings
        w = FaultyCamera(gp.Camera())
        cam = GPhoto2Camera(name="left", device=w)
        try:
            cam.configure(CameraSettings(image_format="raw"))
            out(msg=None)
        except BctscanError as exc:
            out(msg=str(exc), code=exc.exit_code, sets=w.calls.get("set_single_config", 0))
    """,
    )
    assert out["msg"] and "bctscan[raw]" in out["msg"] and "left camera" in out["msg"]
    assert out["code"] == 3 and out["sets"] == 0


def test_both_cameras_capture_and_download_into_one_capture_folder(
    vcam, tmp_path, gp_prelude, run_gphoto
):
    dest = tmp_path / "caps" / "shot1"
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig, lw, rw = pair()
        out(**shoot(rig, {str(dest)!r}), parent=listing({str(dest.parent)!r}))
    """,
    )
    assert out["ok"], out
    assert out["parent"] == ["shot1"], "nothing beside the capture"
    assert sorted(p.name for p in dest.iterdir()) == [
        "capture.json",
        "left.jpg",
        "rig.json",
        "right.jpg",
    ]
    vcam_shas = _shas(vcam)
    for role in ("left", "right"):
        assert hashlib.sha256((dest / f"{role}.jpg").read_bytes()).hexdigest() in vcam_shas, (
            "the file exactly as the camera holds it"
        )
        assert not (dest / f"{role}.jpg").stat().st_mode & stat.S_IWUSR
    from bctscan.rig import CaptureFolder

    cap = CaptureFolder(dest)
    assert cap.verify() == []
    meta = cap.meta
    assert (
        meta["frames"]["left"]["serial"] == "VC-LEFT"
        and meta["frames"]["right"]["serial"] == "VC-RIGHT"
    )
    for role in ("left", "right"):
        ex = meta["frames"][role]["extra"]
        assert ex["camera_file"].startswith("/store_00010001/DCIM/") and ex["camera_file"].endswith(
            ".JPG"
        )
        assert ex["file_time"] >= ex["trigger_time"] and ex["downloaded"] >= ex["file_time"]
        assert ex["settings"]["aperture"] == "f/8", "the value the camera accepted is recorded"
    # the profile's 1/60 s is not on the virtual body's list (1/50 is): the frame records what it
    # took
    assert meta["frames"]["left"]["exposure_s"] == 0.01
    trig = meta["meta"]["trigger"]
    assert trig["mode"] == "usb" and trig["limit_s"] == 0.05 and trig["ok"] is True
    assert trig["skew_s"] == max(trig["trigger_skew_s"], trig["file_skew_s"]) == meta["skew_s"]
    assert (
        min(trig["offset_s"].values()) == 0.0
        and max(trig["offset_s"].values()) == trig["file_skew_s"]
    )
    assert trig["lag_s"]["left"] == trig["file_s"]["left"] - trig["trigger_s"]["left"] >= 0
    assert meta["meta"]["rig_qa"]["ok"] is True
    assert meta["meta"]["camera_settings"]["right"]["settings"]["aperture"]["status"] == "set"
    assert cap.profile().trigger.skew_limit_s == 0.05


def test_settings_that_end_up_different_are_a_qa_warning(vcam, tmp_path, gp_prelude, run_gphoto):
    """The right camera refuses every change (libgphoto2's generic GP_ERROR from
    set_single_config): it keeps f/2.8 while the left takes f/8."""
    dest = tmp_path / "c"
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig, lw, rw = pair(right_faults={{"set_single_config": [gp.GP_ERROR]}})
        out(**shoot(rig, {str(dest)!r}))
    """,
    )
    assert out["ok"], out
    assert any("differ in aperture (f/8 vs f/2.8)" in w for w in out["warnings"])
    assert any(w.startswith("right camera: aperture f/8 was refused") for w in out["warnings"])
    assert (
        json.loads((dest / "capture.json").read_text())["meta"]["rig_qa"]["warnings"]
        == out["warnings"]
    )


def test_a_difference_the_profile_asks_for_is_no_warning(vcam, tmp_path, gp_prelude, run_gphoto):
    dest = tmp_path / "c"
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        from bctscan.rig import CameraSettings
        right = CameraSpec(serial="VC-RIGHT", settings=CameraSettings(aperture=5.6))
        prof = RigProfile(kind="gphoto2", left=CameraSpec(serial="VC-LEFT"), right=right, side=None)
        rig, lw, rw = pair(prof=prof)
        out(**shoot(rig, {str(dest)!r}))
    """,
    )
    assert out["ok"], out
    assert not any("aperture" in w for w in out["warnings"])
    meta = json.loads((dest / "capture.json").read_text())
    assert meta["frames"]["right"]["extra"]["settings"]["aperture"] == "f/5.6"
    assert meta["frames"]["left"]["extra"]["settings"]["aperture"] == "f/8"


def test_wired_release_arms_both_and_waits_for_both_files(vcam, tmp_path, gp_prelude, run_gphoto):
    """The wrapper fires the virtual camera when armed, as a release cable would; the new-file
    events are libgphoto2's own (GP_EVENT_FILE_ADDED)."""
    dest = tmp_path / "wired"
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        from bctscan.rig import TriggerSpec
        rig, lw, rw = pair(prof=profile(trigger=TriggerSpec(mode="wired", wired_timeout_s=10)))
        def release():
            lw.fire = rw.fire = True
        out(**shoot(rig, {str(dest)!r}, on_armed=release))
    """,
    )
    assert out["ok"], out
    meta = json.loads((dest / "capture.json").read_text())
    trig = meta["meta"]["trigger"]
    # wired: the software cannot know when the cable fired; the file times tell the skew
    assert trig["mode"] == "wired" and trig["trigger_skew_s"] == 0.0
    assert (
        trig["skew_s"]
        == trig["file_skew_s"]
        == abs(trig["file_s"]["left"] - trig["file_s"]["right"])
    )
    assert meta["frames"]["left"]["extra"]["file_time"] >= meta["frames"]["left"]["timestamp"]
    vcam_shas = _shas(vcam)
    assert hashlib.sha256((dest / "left.jpg").read_bytes()).hexdigest() in vcam_shas


def test_wired_release_never_pressed_times_out_with_advice(vcam, tmp_path, gp_prelude, run_gphoto):
    dest = tmp_path / "wired"
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        from bctscan.rig import TriggerSpec
        rig, lw, rw = pair(prof=profile(trigger=TriggerSpec(mode="wired", wired_timeout_s=1.5)))
        t0 = time.monotonic()
        r = shoot(rig, {str(dest)!r})
        out(**r, took=time.monotonic() - t0, parent=listing({str(tmp_path)!r}))
    """,
    )
    assert not out["ok"] and out["exit_code"] == 3
    assert "took no picture within 1.5 s of arming" in out["error"]
    assert "wired release is plugged" in out["error"]
    assert out["took"] < 10
    assert "wired" not in out["parent"] and not any(n.startswith("wired.") for n in out["parent"])


def test_the_same_camera_in_two_places_is_refused(vcam, tmp_path, gp_prelude, run_gphoto):
    """Two connections to the one virtual body: same serial, same port."""
    dest = tmp_path / "c"
    out = run_gphoto(
        vcam,
        gp_prelude
        + f"""
        rig = Rig(RigProfile(kind="gphoto2", side=None), GPhoto2Camera(name="left"),
                  GPhoto2Camera(name="right"), NullProjector())
        out(**shoot(rig, {str(dest)!r}))
    """,
    )
    assert not out["ok"] and out["exit_code"] == 3
    assert "same camera (serial 0.1" in out["error"]
    assert not dest.exists()


def test_live_preview_says_plainly_when_the_model_has_none(vcam, gp_prelude, run_gphoto):
    out = run_gphoto(
        vcam,
        gp_prelude
        + """
        from bctscan.rig._preview import NoLivePreview, live_preview
        cam = GPhoto2Camera(name="left")
        offered = cam.has_live_preview
        try:
            live_preview(cam)
            msg = None
        except NoLivePreview as exc:
            msg = str(exc)
        out(offered=offered, msg=msg, after=cam.has_live_preview, again=cam.preview())
    """,
    )
    assert out["offered"] is True, "the virtual body advertises live view ..."
    assert out["msg"].startswith("this model has no live preview: the left camera (Nikon DSC D750)")
    assert "viewfinder" in out["msg"]
    assert out["after"] is False and out["again"] is None, (
        "... and once refused it is not asked again"
    )


def test_the_listing_reads_serial_battery_card_and_settings(vcam, gp_prelude, run_gphoto):
    out = run_gphoto(
        vcam,
        gp_prelude
        + """
        from bctscan.rig._inventory import inventory
        cams, notes = inventory()
        out(cams=[c.as_dict() for c in cams], notes=notes)
    """,
    )
    (c,) = out["cams"]
    assert c["model"] == "Nikon DSC D750" and c["port"] == "usb:001,001" and c["serial"] == "0.1"
    assert c["battery_percent"] == 50 and c["card_free_mb"] > 100 and c["error"] == ""
    assert c["settings"]["shutter"] == "0.0100s" and c["settings"]["iso"] is None
    assert out["notes"] == []
