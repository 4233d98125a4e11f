"""Capture QA: quality checks right after the shot, in plain words a nurse can act on.

Each check looks at the two photographs as they came from the cameras (downsampled for speed):

- exposure: too many saturated pixels, or too dark to see the stripes;
- stripes: a strong periodic pattern across the rows of each image;
- landmark: the one clearly wider black stripe near the middle, in each image;
- timing: the two shutters released close enough together (trigger skew);
- framing: the striped torso does not run off the left/right edge and fills enough of the frame.

The stripe period and peak come from the pipeline's own measure (:func:`measure_stripes`); the
landmark's lower bound is the pipeline's (:attr:`ReconstructionParams.landmark_min_ratio`);
the saturation and trigger-skew limits come from :mod:`bctscan.constants`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bctscan._progress import CancelToken, Progress
from bctscan.recon._params import ReconstructionParams

#: Mean grey level (0-255) below which the stripes are too dark to segment reliably.
MIN_BRIGHT_LEVEL = 40.0
#: Stripes are "found" if the spectral peak stands this far above the band's mean power
#: (:func:`bctscan.recon.measure_stripes`: ~2 for noise, hundreds for a stripe image).
MIN_STRIPE_PEAK_RATIO = 20.0
#: The torso must cover at least this share of the frame.
MIN_TORSO_FRACTION = 0.10
#: ...and leave this share of the width free at each side edge.
EDGE_MARGIN_FRACTION = 0.01
#: Upper bound of the landmark ratio measured on the photograph itself (widest dark run /
#: median dark run, about 3 for the slide). The pipeline's ``landmark_max_ratio`` is far looser
#: because it measures thresholded stripes, in which the narrow black stripes shrink; on the
#: raw picture a ratio above this is a shadow or an edge, not the landmark.
LANDMARK_MAX_RATIO_RAW = 4.5


@dataclass(frozen=True)
class Check:
    """One quality check.

    Attributes
    ----------
    key : str
        ``"exposure"``, ``"stripes"``, ``"landmark"``, ``"timing"`` or ``"framing"``.
    ok : bool
    text : str
        What was found, in one sentence.
    fix : str
        What to do before retaking; empty when ``ok``.
    """

    key: str
    ok: bool
    text: str
    fix: str = ""


@dataclass
class CaptureQA:
    """The checks of one stereo capture and the measures behind them.

    Attributes
    ----------
    checks : list of Check
    measures : dict
        Per side (``"left"``, ``"right"``): ``saturated_fraction``, ``p95_level`` (0-255),
        ``stripe_peak_ratio``, ``stripe_period_px`` (full-size px), ``landmark_ratio``,
        ``fraction`` (striped share of the frame), ``touches_left``/``touches_right``; and
        ``skew_s`` (s) when the trigger skew was given.
    """

    checks: list[Check] = field(default_factory=list)
    measures: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when every check passed.

        Returns
        -------
        bool
        """
        return all(c.ok for c in self.checks)

    def failed(self) -> list[Check]:
        """The checks that did not pass, in order.

        Returns
        -------
        list of Check
        """
        return [c for c in self.checks if not c.ok]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (saved with the capture).

        Returns
        -------
        dict
            ``{"ok": bool, "checks": {key: {"ok", "text"}}, "measures": {...}}``.
        """
        return {
            "ok": self.ok,
            "checks": {c.key: {"ok": c.ok, "text": c.text} for c in self.checks},
            "measures": self.measures,
        }


def _small(img: np.ndarray, width: int = 752) -> np.ndarray:
    """Grey uint8 copy at most ``width`` px wide (INTER_AREA)."""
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
    """Full-size grey image on the 0-255 scale (float for 16-bit input)."""
    a = np.asarray(img)
    if a.ndim == 3:
        a = a.mean(axis=2)
    if a.dtype == np.uint16:
        a = a / 257.0
    return a


def _resize_mask(mask: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Nearest-neighbour resize of a boolean mask to ``shape[:2]``."""
    import cv2

    return (
        cv2.resize(mask.astype(np.uint8), (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST) > 0
    )


def stripe_measures(img8: np.ndarray, period: float | None = None) -> dict[str, Any]:
    """The striped area of a grey picture: where the local contrast at the stripe scale is high.

    Parameters
    ----------
    img8 : (M, N) uint8 or float ndarray, 0-255
    period : float, optional
        Stripe period at this image's scale, px; 9 px when unknown.

    Returns
    -------
    dict
        ``period_px`` (float, px) and ``mask`` ((M, N) bool ndarray).
    """
    import cv2

    a = img8.astype(np.float32)
    if period is None or not np.isfinite(period):
        period = 9.0
    p = max(3, int(round(period))) if np.isfinite(period) else 9
    mean = cv2.blur(a, (p, p))
    sq = cv2.blur(a * a, (p, p))
    std = np.sqrt(np.maximum(sq - mean * mean, 0))
    mask = std > max(8.0, 0.25 * float(np.percentile(std, 99)))
    mask = (
        cv2.morphologyEx(
            mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((p * 2 + 1, p * 2 + 1), np.uint8)
        )
        > 0
    )
    return {"period_px": period, "mask": mask}


def landmark_ratio(img8: np.ndarray, period: float, mask: np.ndarray) -> float:
    """How much wider the widest dark run near the middle is than the usual one.

    Parameters
    ----------
    img8 : (M, N) ndarray, 0-255
    period : float
        Stripe period, px at this image's scale.
    mask : (M, N) bool ndarray
        The striped area (:func:`stripe_measures`).

    Returns
    -------
    float
        Median over the middle half of the rows of (widest dark run) / (median dark run):
        about 3 for the slide; 0 when too few stripes are seen.
    """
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


def check_capture(
    left: np.ndarray,
    right: np.ndarray,
    skew_s: float | None = None,
    *,
    params: ReconstructionParams | None = None,
) -> CaptureQA:
    """Run every capture check on a stereo pair.

    Parameters
    ----------
    left, right : (M, N) or (M, N, 3) uint8 or uint16 ndarray
        The photographs as read by :func:`bctscan.io.read_image` (BGR when colour).
    skew_s : float, optional
        Trigger skew between the two cameras, s; the timing check is skipped when None.
    params : ReconstructionParams, optional
        The pipeline's parameters (default: the defaults); the landmark check uses its
        ``landmark_min_ratio``.

    Returns
    -------
    CaptureQA
    """
    from bctscan.constants import MAX_SATURATED_FRACTION, MAX_TRIGGER_SKEW_S
    from bctscan.recon._gabor import measure_stripes

    params = params or ReconstructionParams()
    res = CaptureQA()
    sat, dark, found, marks, frames = {}, {}, {}, {}, {}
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
        marks[side] = landmark_ratio(full, period, _resize_mask(m["mask"], full.shape))
        mask = m["mask"]
        cols = np.flatnonzero(mask.any(axis=0))
        margin = max(1, int(mask.shape[1] * EDGE_MARGIN_FRACTION))
        frames[side] = {
            "fraction": float(mask.mean()),
            "touches_left": bool(cols.size and cols[0] < margin),
            "touches_right": bool(cols.size and cols[-1] >= mask.shape[1] - margin),
        }
        res.measures[side] = {
            "saturated_fraction": sat[side],
            "p95_level": dark[side],
            "stripe_peak_ratio": found[side],
            "stripe_period_px": period,
            "landmark_ratio": marks[side],
            **frames[side],
        }

    too_bright = [s for s in sat if sat[s] > MAX_SATURATED_FRACTION]
    too_dark = [s for s in dark if dark[s] < MIN_BRIGHT_LEVEL]
    if too_bright:
        res.checks.append(
            Check(
                "exposure",
                False,
                f"Too bright ({_which(too_bright)}: {max(sat.values()):.0%} of it white).",
                "Lower the room light or close the camera aperture one stop, then retake.",
            )
        )
    elif too_dark:
        res.checks.append(
            Check(
                "exposure",
                False,
                f"Too dark ({_which(too_dark)}).",
                "Dim the room light less, or check the projector is on, then retake.",
            )
        )
    else:
        res.checks.append(Check("exposure", True, "Exposure is good."))

    no_stripes = [s for s in found if found[s] < MIN_STRIPE_PEAK_RATIO]
    res.checks.append(
        Check(
            "stripes",
            not no_stripes,
            "Stripes found in both pictures."
            if not no_stripes
            else f"No clear stripes in {_the_which(no_stripes)}.",
            "Check the projector shows the stripes on the patient, then retake.",
        )
    )
    low, high = params.landmark_min_ratio, LANDMARK_MAX_RATIO_RAW
    no_mark = [s for s in marks if not (low <= marks[s] <= high)]
    res.checks.append(
        Check(
            "landmark",
            not no_mark,
            "Wide reference stripe found in both pictures."
            if not no_mark
            else f"The wide reference stripe is not visible in {_the_which(no_mark)}.",
            "Ask the patient to stand in the middle, facing the cameras, then retake.",
        )
    )
    if skew_s is not None:
        ok = skew_s <= MAX_TRIGGER_SKEW_S
        res.measures["skew_s"] = skew_s
        res.checks.append(
            Check(
                "timing",
                ok,
                f"Both cameras fired together ({skew_s * 1000:.0f} ms apart)."
                if ok
                else f"The cameras fired {skew_s * 1000:.0f} ms apart (limit "
                f"{MAX_TRIGGER_SKEW_S * 1000:.0f} ms).",
                "Retake; if it happens again, check both camera cables.",
            )
        )
    cut = [s for s, f in frames.items() if f["touches_left"] or f["touches_right"]]
    small_area = [s for s, f in frames.items() if f["fraction"] < MIN_TORSO_FRACTION]
    if small_area:
        res.checks.append(
            Check(
                "framing",
                False,
                "The torso is too small or missing in the picture.",
                "Ask the patient to stand on the floor mark, then retake.",
            )
        )
    elif cut:
        res.checks.append(
            Check(
                "framing",
                False,
                f"The torso runs off the side of {_the_which(cut)}.",
                "Ask the patient to step to the middle of the floor mark, then retake.",
            )
        )
    else:
        res.checks.append(Check("framing", True, "The torso is inside the frame."))
    return res


def run_capture_checks(
    left: np.ndarray,
    right: np.ndarray,
    skew_s: float | None = None,
    *,
    params: ReconstructionParams | None = None,
    progress: Progress | None = None,
    cancel: CancelToken | None = None,
) -> CaptureQA:
    """:func:`check_capture` as a worker target (reports the ``"check"`` stage at 0).

    Parameters
    ----------
    left, right, skew_s, params
        As :func:`check_capture`.
    progress : Progress, optional
    cancel : CancelToken, optional
        Accepted for the worker protocol; the checks take well under a second.

    Returns
    -------
    CaptureQA
    """
    if progress:
        progress("check", 0.0)
    return check_capture(left, right, skew_s, params=params)
