"""The rig's part of a capture, in the nurse's words: the slide, the trigger timing, the settings.

Qt-free helpers of the capture page (:mod:`ui.pages_capture`): the stripe slide the app
projects and the picture checks completed with the rig's own (timing, camera settings).
"""

from __future__ import annotations


def projector_gamma(handle) -> float:
    """The tone curve of the projector the slide goes to: 1 for the virtual rig's, 2.2 for a
    video projector fed an sRGB signal (as ``bctscan exposure`` assumes)."""
    return 1.0 if getattr(handle, "kind", "") == "virtual" else 2.2


def app_slide(profile, gamma: float = 1.0):
    """The stripe slide the app projects: the profile's pattern at its white level alpha."""
    from bctscan.recon._assistant import scaled_slide
    from bctscan.rig import render_slide

    return scaled_slide(
        render_slide(profile.pattern), profile.pattern.white_level, projector_gamma=gamma
    )


def settings_words(reports: dict, warnings: list) -> tuple[bool, str, str]:
    """(ok, text, fix) about the cameras' settings (set and read back), in the verdict's words.

    ``ok`` is False when a camera did not take a setting or the two cameras read back different
    values (a warning: the pair is still processed).
    """
    if not reports and not warnings:
        return True, "", ""
    if not warnings:
        taken = []
        for role, rep in reports.items():
            vals = [f"{r.setting} {r.value}" for r in rep.results if r.status == "set" and r.value]
            taken.append(f"{role}: {', '.join(vals) or 'kept as they were'}")
        return (
            True,
            "Both cameras took the rig profile's settings and read them back alike ("
            + "; ".join(taken)
            + ").",
            "",
        )
    return (
        False,
        "Camera settings: " + "; ".join(w.rstrip(".") for w in warnings) + ".",
        "Check the camera settings (or the rig profile) before the next patient; this pair is "
        "still processed.",
    )


def with_rig_checks(qa, result):
    """The picture checks with the rig's own: the trigger timing from the library's trigger and
    file times (against the rig profile's skew limit), and the cameras' settings."""
    from bctscan.recon import Check

    t = result.timing
    if t.ok:
        timing = Check("timing", True, t.message[0].upper() + t.message[1:] + ".")
    else:
        text, _, fix = t.message.partition(". ")
        timing = Check("timing", False, text[0].upper() + text[1:] + ".", fix.rstrip(".") + ".")
    checks = [timing if c.key == "timing" else c for c in qa.checks]
    if not any(c.key == "timing" for c in checks):
        checks.append(timing)
    ok, text, fix = settings_words(result.settings, result.warnings)
    if text:
        checks.append(Check("settings", True, text, fix))  # a warning, never a reason to retake
        qa.measures["settings_ok"] = ok
    qa.checks = checks
    qa.measures["skew_s"] = t.skew_s
    qa.measures["timing"] = t.as_dict()
    return qa
