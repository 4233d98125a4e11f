"""The exposure check on the positioning screen: the library's exposure assistant, in words.

The check takes a few test pairs with the slide on the patient (``bctscan exposure``'s
assistant, :func:`bctscan.recon._assistant.run_assistant`). On a rig whose cameras take remote
settings the test pairs are taken with each proposal in turn (at most :data:`MAX_SHOTS`), like
``bctscan exposure --apply``; otherwise one test pair and a proposal to set by hand. "Apply"
keeps the result: the cameras at the proposed settings, the slide white level alpha in the rig
profile (the capture projects the slide at it), and the patient's settings in the skin-tone store
beside the profile, where the next check of that patient starts from.

The functions here are Qt-free (they run in a worker); :class:`ExposurePanel` is the widget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QFrame, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

#: Test pairs at most, as ``bctscan exposure --apply``.
MAX_SHOTS = 3


@dataclass
class CheckOutcome:
    """What an exposure check found, and what Apply would keep.

    Attributes
    ----------
    result : AssistantResult
    remote : bool
        Both cameras take remote settings (Apply sets them).
    store_path : Path or None
        The skin-tone store (beside the rig profile).
    started_from : str
        Where the test pairs started from, in words ("" for the cameras' own settings).
    """

    result: Any  # bctscan.recon's AssistantResult (imported with the check, not at start-up)
    remote: bool
    store_path: Path | None = None
    started_from: str = ""
    applied: list[str] = field(default_factory=list)


def store_path(profile_path: str) -> Path:
    """The skin-tone store beside the rig profile (the default profile's when none is chosen)."""
    from bctscan.rig import default_profile_path

    p = Path(profile_path) if profile_path else default_profile_path()
    return p.with_name(p.stem + ".exposure.json")


def _controls(rig) -> dict:
    """Per camera, what sets its shutter and ISO (the profile's settings read back, as
    ``bctscan exposure``), for cameras that take settings by profile."""
    from bctscan.exposure_controls import exposure_controls

    return exposure_controls(rig)


def run_check(
    rig, *, gamma: float, patient: str | None, profile_path: str, progress=None, cancel=None
) -> CheckOutcome:
    """Run the exposure assistant on ``rig`` (in a worker).

    Parameters
    ----------
    rig : bctscan.rig.Rig
    gamma : float
        The projector's tone curve (1 for the virtual rig).
    patient : str or None
        The patient's study ID: the test pairs start from the settings kept for them.
    profile_path : str
        The rig profile file ("" for none): the store lies beside it.
    progress : callable, optional
        ``progress(text, fraction)``.
    cancel : threading.Event, optional
        Set: the check stops after the test pair being taken (:class:`bctscan.errors.Cancelled`).

    Returns
    -------
    CheckOutcome
    """
    from bctscan.errors import Cancelled
    from bctscan.recon._assistant import (
        Exposure,
        SkinToneStore,
        accepts_settings,
        run_assistant,
    )
    from bctscan.rig import render_slide

    path = store_path(profile_path)
    store = SkinToneStore(path)
    start = store.start(patient) if patient else None
    controls = _controls(rig)
    cams = {r: controls.get(r) or getattr(rig, r) for r in ("left", "right")}
    remote = all(accepts_settings(c) for c in cams.values())
    fallback = {}
    for role in ("left", "right"):
        s = rig.profile.settings_for(role)
        if s.shutter_s is not None and s.iso is not None:
            fallback[role] = Exposure(s.shutter_s, float(s.iso))
    total = MAX_SHOTS if remote else 1
    if progress:
        progress(f"Taking test pair 1 of up to {total}…", 0.0)

    def shot_done(rec) -> None:
        if progress:
            state = "good" if rec.plan.done else "not yet right"
            more = (
                ""
                if rec.plan.done or rec.number >= total
                else f"; taking test pair {rec.number + 1}…"
            )
            progress(f"Test pair {rec.number}: {state}{more}", rec.number / total)
        if cancel is not None and cancel.is_set():
            raise Cancelled("exposure check cancelled")

    result = run_assistant(
        rig,
        render_slide(rig.profile.pattern),
        apply=remote,
        max_shots=total,
        start=start,
        fallback=fallback,
        projector_gamma=gamma,
        class_bounds=store.class_bounds,
        controls=controls or None,
        progress=shot_done,
    )
    started = f"the settings kept for {patient}" if start is not None else ""
    return CheckOutcome(result, remote, path, started)


def apply_check(rig, outcome: CheckOutcome, *, patient: str | None, profile_path: str) -> list[str]:
    """Keep an exposure check's result (in a worker): cameras, alpha in the profile, the store.

    Returns
    -------
    list of str
        What was done, one plain sentence each.
    """
    from bctscan.recon._assistant import SkinToneStore, _set

    res, done = outcome.result, []
    if outcome.remote:
        controls = _controls(rig)
        last = res.shots[-1].exposures if res.shots else {}
        for role, e in res.exposures.items():
            if last.get(role) != e:  # the last test pair was taken at other settings
                _set(controls.get(role) or getattr(rig, role), role, e)
        done.append(
            "Cameras set: "
            + "; ".join(f"{r} {e.shutter_text} s, ISO {e.iso:g}" for r, e in res.exposures.items())
            + "."
        )
    alpha = round(float(res.alpha), 4)
    rig.profile = with_white_level(rig.profile, alpha)
    if profile_path:
        from bctscan.rig import RigProfile

        saved = with_white_level(RigProfile.load(profile_path), alpha)
        saved.save(profile_path)
        done.append(f"Slide white level {alpha:.0%} saved in the rig profile.")
    else:
        done.append(
            f"Slide white level {alpha:.0%} used until the app closes (no rig profile file "
            "is chosen to keep it in: Tools > Settings)."
        )
    if outcome.store_path is not None and SkinToneStore(outcome.store_path).remember(
        patient or "", res
    ):
        done.append(
            f"Kept for {patient} for the next visit." if patient else "Kept for this skin tone."
        )
    return done


def with_white_level(profile, alpha: float):
    """``profile`` with its slide white level set to ``alpha``."""
    if profile.pattern.white_level == alpha:
        return profile
    pattern = profile.pattern.model_copy(update={"white_level": alpha})
    return type(profile).model_validate({**profile.model_dump(), "pattern": pattern.model_dump()})


def stored_white_level(profile_path: str) -> float | None:
    """The slide white level in the rig profile file (None without a readable file)."""
    if not profile_path or not Path(profile_path).is_file():
        return None
    from bctscan.errors import BctscanError
    from bctscan.rig import RigProfile

    try:
        return RigProfile.load(profile_path).pattern.white_level
    except (BctscanError, OSError, ValueError):
        return None


def _pct(x: float) -> str:
    return f"{x:.0%}" if math.isfinite(x) else "unknown"


def camera_words(outcome: CheckOutcome) -> dict[str, str]:
    """Per camera, what the last test pair showed and what is proposed, in plain words."""
    res = outcome.result
    last = res.shots[-1]
    out = {}
    for role in ("left", "right"):
        m, plan = last.measures[role], last.plan.cameras[role]
        if m.status != "ok":
            seen = m.message or f"the picture is {m.status}"
        else:
            white = (
                "clipped (at least " + _pct(m.white_level) + " estimated)"
                if m.white_clipped
                else _pct(m.white_level)
            )
            seen = (
                f"white stripes at {white} of full scale, {m.saturated:.1%} of the skin "
                f"saturated, contrast {m.contrast:.2f}"
            )
        cur, new = plan.current, plan.proposed
        if plan.ok and abs(plan.change_stops) < 1e-9:
            say = f"good at {cur.shutter_text} s, ISO {cur.iso:g}"
        else:
            turn = "brighter" if plan.change_stops > 0 else "darker"
            say = (
                f"{abs(plan.change_stops):.1f} stop {turn}: {new.shutter_text} s, ISO {new.iso:g} "
                f"(now {cur.shutter_text} s, ISO {cur.iso:g})"
            )
        notes = "; ".join(plan.notes)
        began = res.shots[0].plan.cameras[role].off_stops
        if len(res.shots) > 1 and math.isfinite(began) and abs(began) >= 0.3:
            way = "too bright" if began > 0 else "too dark"
            seen = f"first test pair {abs(began):.1f} stop {way}; last: {seen}"
        out[role] = f"{seen[0].upper()}{seen[1:]}. Proposed: {say}." + (
            f" {notes}." if notes else ""
        )
    return out


def headline(outcome: CheckOutcome) -> str:
    """One sentence for the top of the result."""
    res = outcome.result
    n = len(res.shots)
    pairs = f"{n} test pair{'s' if n != 1 else ''}"
    if res.converged:
        return f"Exposure good after {pairs}."
    if not outcome.remote:
        return f"Exposure needs a change ({pairs}): set the cameras by hand as proposed below."
    return f"Exposure not right yet after {pairs}: the proposal below is the next step."


def summary_html(outcome: CheckOutcome) -> str:
    """The result as rich text: headline, per camera, the slide level and the skin tone."""
    res = outcome.result
    words = camera_words(outcome)
    lines = [f"<b>{headline(outcome)}</b>"]
    lines += [f"<b>{role.capitalize()} camera:</b> {words[role]}" for role in ("left", "right")]
    extra = [f"slide white level {_pct(res.alpha)}"]
    if res.skin_class:
        extra.append(f"{res.skin_class} skin tone")
    if outcome.started_from:
        extra.append(f"started from {outcome.started_from}")
    text = " · ".join(extra)
    lines.append(text[0].upper() + text[1:] + ".")
    return "<br>".join(lines)


class ExposurePanel(QFrame):
    """The exposure check's button, progress line, Cancel, result and Apply."""

    check_requested = Signal()
    cancel_requested = Signal()
    apply_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("exposurePanel")
        outer = QVBoxLayout(self)
        outer.setContentsMargins(0, 0, 0, 0)
        row = QHBoxLayout()
        self.check_button = QPushButton("Exposure check")
        self.check_button.setObjectName("exposureCheckButton")
        self.check_button.clicked.connect(self.check_requested)
        self.progress = QLabel("")
        self.progress.setObjectName("exposureProgress")
        self.progress.setWordWrap(True)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setObjectName("exposureCancel")
        self.cancel_button.clicked.connect(self.cancel_requested)
        self.cancel_button.hide()
        self.apply_button = QPushButton("Apply")
        self.apply_button.setObjectName("exposureApply")
        self.apply_button.clicked.connect(self.apply_requested)
        self.apply_button.hide()
        row.addWidget(self.check_button)
        row.addWidget(self.progress, 1)
        row.addWidget(self.cancel_button)
        row.addWidget(self.apply_button)
        outer.addLayout(row)
        self.result = QLabel("")
        self.result.setObjectName("exposureResult")
        self.result.setWordWrap(True)
        self.result.hide()
        outer.addWidget(self.result)

    def set_running(self, running: bool) -> None:
        """A check is (or is no longer) running."""
        self.check_button.setEnabled(not running)
        self.cancel_button.setVisible(running)
        if running:
            self.apply_button.hide()
            self.result.hide()

    def set_progress(self, text: str) -> None:
        self.progress.setText(text)

    def show_outcome(self, outcome: CheckOutcome) -> None:
        """Show what the check found; Apply where there is something to keep."""
        self.set_running(False)
        self.progress.setText("")
        self.result.setText(summary_html(outcome))
        self.result.setProperty("level", "ok" if outcome.result.converged else "warn")
        self.result.style().unpolish(self.result)
        self.result.style().polish(self.result)
        self.result.show()
        self.apply_button.setText("Apply" if outcome.remote else "Keep the slide level")
        self.apply_button.setEnabled(True)
        self.apply_button.show()

    def show_applied(self, done: list[str]) -> None:
        self.apply_button.setEnabled(False)
        self.apply_button.setText("Applied")
        self.progress.setText(" ".join(done))

    def reset(self) -> None:
        """Nothing checked yet (a new patient)."""
        self.set_running(False)
        self.progress.setText("")
        self.result.setText("")
        self.result.hide()
        self.apply_button.hide()
