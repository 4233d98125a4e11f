"""Matching the profile's settings to the choices Nikon, Canon and Sony bodies offer.

The choice lists are as libgphoto2 reports them for those makers' bodies (the virtual camera
offers only shutter, aperture, autofocus and capture target; the stack tests cover those).
"""

import pytest

from bctscan.rig._profile import CameraSettings, RigProfile
from bctscan.rig._setting_choices import choose
from bctscan.rig._settings import SettingResult, SettingsReport, compare

NIKON_QUALITY = [
    "JPEG Basic",
    "JPEG Normal",
    "JPEG Fine",
    "NEF (Raw)",
    "NEF+Basic",
    "NEF+Normal",
    "NEF+Fine",
]
CANON_FORMAT = [
    "Large Fine JPEG",
    "Large Normal JPEG",
    "Medium Fine JPEG",
    "Small Fine JPEG",
    "RAW",
    "RAW + Large Fine JPEG",
]
SONY_QUALITY = ["Standard", "Fine", "Extra Fine", "RAW", "RAW+JPEG"]


@pytest.mark.parametrize(
    "choices, fine, raw, both",
    [
        (NIKON_QUALITY, "JPEG Fine", "NEF (Raw)", "NEF+Fine"),
        (CANON_FORMAT, "Large Fine JPEG", "RAW", "RAW + Large Fine JPEG"),
        (SONY_QUALITY, "Fine", "RAW", "RAW+JPEG"),
    ],
)
def test_image_format_per_maker(choices, fine, raw, both):
    assert choose("image_format", "jpeg-fine", choices) == fine
    assert choose("image_format", "raw", choices) == raw
    assert choose("image_format", "raw+jpeg", choices) == both


def test_iso_shutter_aperture_written_the_makers_ways():
    assert choose("iso", "200", ["Auto", "100", "200", "400"]) == "200"
    assert choose("iso", "200", ["ISO 100", "ISO 200"]) == "ISO 200"
    assert choose("iso", "200", ["Auto", "100", "400"]) is None
    assert choose("shutter", "1/60", ["1/50", "1/60", "1/80"]) == "1/60"  # Canon
    assert choose("shutter", "1/60", ["0.0200s", "0.0166s", "0.0125s"]) == "0.0166s"  # Nikon
    assert choose("shutter", "1/60", ["1/30", "1/125"]) is None
    assert choose("aperture", "f/8", ["5.6", "8", "11"]) == "8"  # Canon
    assert choose("aperture", "f/8", ["f/7.1", "f/8", "f/9"]) == "f/8"  # Nikon, Sony
    assert choose("aperture", "f/8", ["f/7.1", "f/9"]) is None


def test_white_balance_focus_power_off_review_and_target():
    assert (
        choose("white_balance", "daylight", ["Auto", "Sunny", "Incandescent", "Cloudy"]) == "Sunny"
    )
    assert choose("white_balance", "daylight", ["Auto", "Daylight", "Shadow"]) == "Daylight"
    assert choose("white_balance", "tungsten", ["Auto", "Incandescent"]) == "Incandescent"
    assert choose("focus", "manual", ["Manual", "AF-S", "AF-C"]) == "Manual"
    assert choose("focus", "manual", ["One Shot", "AI Focus", "AI Servo"]) is None
    assert choose("focus", "manual", ["On", "Off"]) == "Off"
    assert choose("auto_power_off", "disable", ["1 min", "4 min", "Disable"]) == "Disable"
    assert choose("image_review", "off", ["Off", "2 seconds", "Hold"]) == "Off"
    assert choose("capture_target", "ram", ["Internal RAM", "Memory card"]) == "Internal RAM"
    assert choose("capture_target", "card", ["Internal RAM", "Memory card"]) == "Memory card"


def test_profile_refuses_automatic_white_balance_and_a_shutter_that_is_no_time():
    with pytest.raises(ValueError, match="white balance must be a fixed preset"):
        CameraSettings(white_balance="Auto")
    with pytest.raises(ValueError, match="shutter 'bulb' is not a time"):
        CameraSettings(shutter="bulb")
    assert CameraSettings(shutter="1/125").shutter_s == pytest.approx(0.008)


def _report(role, **values):
    return SettingsReport(
        role,
        "Nikon D70s",
        role.upper(),
        [SettingResult(k, None, k, v, "kept") for k, v in values.items()],
    )


def test_compare_warns_only_where_the_cameras_read_back_differently():
    reports = {
        "left": _report("left", iso="200", shutter="0.0166s", aperture="f/8"),
        "right": _report("right", iso="200", shutter="1/60", aperture="f/5.6"),
    }
    warn = compare(reports)
    assert warn == [
        "the left and right cameras differ in aperture (f/8 vs f/5.6): set both alike, or write "
        "the difference into the rig profile"
    ], "0.0166s and 1/60 are one shutter time"
    assert compare(reports, same={"iso", "shutter"}) == []
    one_lacks = {"left": _report("left", iso="200"), "right": _report("right", iso=None)}
    assert "ISO (200 vs not readable over USB)" in compare(one_lacks)[0]


def test_settings_for_a_camera_with_its_own():
    p = RigProfile(
        right=RigProfile().right.model_copy(update={"settings": CameraSettings(iso=400)})
    )
    assert p.settings_for("left").iso == 200 and p.settings_for("right").iso == 400
