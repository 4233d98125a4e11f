"""Quality checks right after the shot, in plain words (Qt-free; runs in a worker).

Each check looks at the two photographs as they came from the cameras (downsampled for speed):

- exposure: too many saturated pixels, or too dark to see the stripes;
- stripes: a strong periodic pattern across the rows of each image;
- landmark: the one clearly wider black stripe near the middle, in each image;
- timing: the two shutters released close enough together (trigger skew);
- framing: the striped torso does not run off the left/right edge and fills enough of the frame.

Where the reconstruction library offers its own stage functions for stripe frequency and the
landmark they are preferred (see :func:`_recon_hooks`); otherwise the simple measures here are
used. Thresholds come from :mod:`bctscan.constants` where they exist there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Mean grey level (0-255) below which the stripes are too dark to segment reliably.
MIN_BRIGHT_LEVEL = 40.0
#: Stripes are "found" if the spectral peak stands this far above the band's mean power
#: (:func:`bctscan.recon.measure_stripes`: ~2 for noise, hundreds for a stripe image).
MIN_STRIPE_PEAK_RATIO = 20.0
#: The torso must cover at least this share of the frame.
MIN_TORSO_FRACTION = 0.10
#: ...and leave this share of the width free at each side edge.
EDGE_MARGIN_FRACTION = 0.01


@dataclass(frozen=True)
class Check:
    """One quality check: ``ok`` and a sentence a nurse can act on."""

    key: str
    ok: bool
    text: str
    fix: str = ""


@dataclass
class QAResult:
    checks: list[Check] = field(default_factory=list)
    measures: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def failed(self) -> list[Check]:
        return [c for c in self.checks if not c.ok]

    def as_dict(self) -> dict:
        return {"ok": self.ok, "checks": {c.key: {"ok": c.ok, "text": c.text} for c in self.checks},
                "measures": self.measures}


def _small(img: np.ndarray, width: int = 752) -> np.ndarray:
    import cv2

    a = np.asarray(img)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY)
    if a.dtype == np.uint16:
        a = (a >> 8).astype(np.uint8)
    if a.shape[1] > width:
        f = width / a.shape[1]
        a = cv2.resize(a, (width, max(1, round(a.shape[0] * f))), interpolation=cv2.INTER_AREA)
    return a


def _full8(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 3:
        a = a.mean(axis=2)
    if a.dtype == np.uint16:
        a = a / 257.0
    return a


def cv2_resize_mask(mask: np.ndarray, shape) -> np.ndarray:
    import cv2

    return cv2.resize(mask.astype(np.uint8), (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST) > 0


def stripe_measures(img8: np.ndarray, period: float | None = None) -> dict:
    """Striped-area mask of a grey image, given the stripe period at this image's scale (px)."""
    import cv2

    a = img8.astype(np.float32)
    if period is None or not np.isfinite(period):
        period = 9.0
    # striped area: local contrast at the stripe scale
    p = max(3, int(round(period))) if np.isfinite(period) else 9
    mean = cv2.blur(a, (p, p))
    sq = cv2.blur(a * a, (p, p))
    std = np.sqrt(np.maximum(sq - mean * mean, 0))
    mask = std > max(8.0, 0.25 * float(np.percentile(std, 99)))
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((p * 2 + 1, p * 2 + 1), np.uint8)) > 0
    return {"period_px": period, "mask": mask}


def landmark_ratio(img8: np.ndarray, period: float, mask: np.ndarray) -> float:
    """Median over rows of (widest dark run near the middle) / (median dark run) — about 3 for the slide."""
    import cv2

    if not np.isfinite(period) or period < 2:
        return 0.0
    a = img8.astype(np.float32)
    win = max(3, int(round(period * 2)) | 1)
    local = cv2.blur(a, (win, 1))
    dark = (a < local) & mask
    h, w = a.shape
    ratios = []
    for r in range(h // 4, 3 * h // 4, max(1, h // 80)):
        row = dark[r].astype(np.int8)
        d = np.diff(np.concatenate([[0], row, [0]]))
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        lengths = ends - starts
        ok = lengths >= max(1, period * 0.2)
        if ok.sum() < 6:
            continue
        lengths = lengths[ok]
        ratios.append(float(lengths.max()) / float(np.median(lengths)))
    return float(np.median(ratios)) if ratios else 0.0


def _which(sides: list[str], noun: str = "picture") -> str:
    """['left'] -> 'left picture'; ['left', 'right'] -> 'both pictures'."""
    return f"both {noun}s" if len(sides) > 1 else f"{sides[0]} {noun}"


def _the_which(sides: list[str], noun: str = "picture") -> str:
    """['left'] -> 'the left picture'; ['left', 'right'] -> 'both pictures'."""
    return _which(sides, noun) if len(sides) > 1 else f"the {_which(sides, noun)}"


def check_pair(left: np.ndarray, right: np.ndarray, skew_s: float | None = None) -> QAResult:
    """Run every check on a stereo pair (arrays as read by :func:`bctscan.io.read_image`)."""
    from bctscan.constants import MAX_SATURATED_FRACTION, MAX_TRIGGER_SKEW_S

    res = QAResult()
    sat, dark, found, marks, frames = {}, {}, {}, {}, {}
    from bctscan.recon import measure_stripes

    for side, img in (("left", left), ("right", right)):
        full = _full8(img)
        sat[side] = float(np.mean(full >= 254.5))
        small = _small(img)
        f = full.shape[1] / small.shape[1]
        dark[side] = float(np.percentile(small, 95))
        try:
            spec = measure_stripes(full.astype(np.float32))  # the pipeline's own stripe measure
            found[side], period = float(spec.peak_ratio), float(spec.period_px)
        except (ZeroDivisionError, ValueError, FloatingPointError):  # a blank image has no peak
            found[side], period = 0.0, float("nan")
        m = stripe_measures(small, period / f if np.isfinite(period) else None)
        marks[side] = landmark_ratio(full, period, cv2_resize_mask(m["mask"], full.shape))
        mask = m["mask"]
        cols = np.flatnonzero(mask.any(axis=0))
        margin = max(1, int(mask.shape[1] * EDGE_MARGIN_FRACTION))
        frames[side] = {
            "fraction": float(mask.mean()),
            "touches_left": bool(cols.size and cols[0] < margin),
            "touches_right": bool(cols.size and cols[-1] >= mask.shape[1] - margin),
        }
        res.measures[side] = {"saturated_fraction": sat[side], "p95_level": dark[side],
                              "stripe_peak_ratio": found[side], "stripe_period_px": period,
                              "landmark_ratio": marks[side], **frames[side]}

    too_bright = [s for s in sat if sat[s] > MAX_SATURATED_FRACTION]
    too_dark = [s for s in dark if dark[s] < MIN_BRIGHT_LEVEL]
    if too_bright:
        res.checks.append(Check("exposure", False, f"Too bright ({_which(too_bright)}: "
                                f"{max(sat.values()):.0%} of it white).",
                                "Lower the room light or close the camera aperture one stop, then retake."))
    elif too_dark:
        res.checks.append(Check("exposure", False, f"Too dark ({_which(too_dark)}).",
                                "Dim the room light less, or check the projector is on, then retake."))
    else:
        res.checks.append(Check("exposure", True, "Exposure is good."))

    no_stripes = [s for s in found if found[s] < MIN_STRIPE_PEAK_RATIO]
    res.checks.append(Check("stripes", not no_stripes,
                            "Stripes found in both pictures." if not no_stripes else
                            f"No clear stripes in {_the_which(no_stripes)}.",
                            "Check the projector shows the stripes on the patient, then retake."))
    no_mark = [s for s in marks if not (2.0 <= marks[s] <= 4.5)]  # the bounds find_landmark uses
    res.checks.append(Check("landmark", not no_mark,
                            "Wide reference stripe found in both pictures." if not no_mark else
                            f"The wide reference stripe is not visible in {_the_which(no_mark)}.",
                            "Ask the patient to stand in the middle, facing the cameras, then retake."))
    if skew_s is not None:
        ok = skew_s <= MAX_TRIGGER_SKEW_S
        res.measures["skew_s"] = skew_s
        res.checks.append(Check("timing", ok,
                                f"Both cameras fired together ({skew_s * 1000:.0f} ms apart)." if ok else
                                f"The cameras fired {skew_s * 1000:.0f} ms apart (limit "
                                f"{MAX_TRIGGER_SKEW_S * 1000:.0f} ms).",
                                "Retake; if it happens again, check both camera cables."))
    cut = [s for s, f in frames.items() if f["touches_left"] or f["touches_right"]]
    small_area = [s for s, f in frames.items() if f["fraction"] < MIN_TORSO_FRACTION]
    if small_area:
        res.checks.append(Check("framing", False, "The torso is too small or missing in the picture.",
                                "Ask the patient to stand on the floor mark, then retake."))
    elif cut:
        res.checks.append(Check("framing", False, f"The torso runs off the side of {_the_which(cut)}.",
                                "Ask the patient to step to the middle of the floor mark, then retake."))
    else:
        res.checks.append(Check("framing", True, "The torso is inside the frame."))
    return res


def run_checks(left, right, skew_s=None, *, progress=None, cancel=None) -> QAResult:
    """:func:`check_pair` as a worker-process target."""
    if progress:
        progress("check", 0.0)
    return check_pair(left, right, skew_s)
