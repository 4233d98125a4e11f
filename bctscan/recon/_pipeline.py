"""The pipeline runner: a table of stages, run in order, each returning a frozen record.

Stages 1-6 (:mod:`bctscan.recon._image_stages`) run on both images side by side (two threads:
the FFTs, OpenCV and most numpy kernels release the GIL); stages 7-9
(:mod:`bctscan.recon._pair_stages`) run on the pair. Between stages the runner reports
progress (by each stage's share of a typical run's time), checks for cancellation, applies the
stage's refusals and frees the records no later stage reads. The QA record is assembled from
the records at the end.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bctscan._progress import Progress
from bctscan.calib._format import StereoCalibration
from bctscan.errors import Cancelled, InputError, ReconstructionError
from bctscan.io import read_image
from bctscan.recon import _image_stages as img
from bctscan.recon import _pair_stages as pair_stages
from bctscan.recon._context import RunContext
from bctscan.recon._debug import debug_images
from bctscan.recon._image_stages import ImageRecords
from bctscan.recon._labels import NO_SLOT
from bctscan.recon._landmark import widest_gap_hint
from bctscan.recon._pair_stages import PairRecords
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._qa import ReconstructionQA
from bctscan.recon._rectify import rectification
from bctscan.recon._result import Reconstruction


@dataclass(frozen=True)
class Stage:
    """One row of the pipeline's table.

    Attributes
    ----------
    name : str
        Reported to ``progress``, the key in ``Reconstruction.timings`` and the attribute of
        the records (:class:`ImageRecords` / :class:`PairRecords`) that holds its result.
    words : str
        What the stage does, for the operator (``progress`` shows it).
    weight : float
        Share of a typical run's time (the progress bar moves by it).
    run : callable
        ``run(ctx, image)`` on each image, or ``run(ctx, left, right, pair)`` on the pair.
    on_pair : bool
    check : callable or None
        ``check(ctx, left, right)`` once both images have the record: refusals and warnings.
    frees : tuple of str
        Earlier records no later stage reads (kept in debug runs, for the stage images).
    """

    name: str
    words: str
    weight: float
    run: Callable[..., Any]
    on_pair: bool = False
    check: Callable[..., None] | None = None
    frees: tuple[str, ...] = ()


# ------------------------------------------------------------------ refusals and warnings --
def _check_spectrum(ctx: RunContext, *images: ImageRecords) -> None:
    p = ctx.p
    for im in images:
        s = im.spectrum.overall
        if not np.isfinite(s.period_px) or s.peak_ratio < p.min_peak_ratio:
            raise ReconstructionError(
                f"no stripes found in the {im.name} image (spectral peak {s.peak_ratio:.1f}x "
                f"background, need {p.min_peak_ratio:g}x); check the projector is on, shows the "
                "stripe slide and is in focus"
            )
        if abs(np.degrees(s.angle_rad)) > p.max_stripe_tilt_deg:
            raise ReconstructionError(
                f"the stripes in the {im.name} image are not vertical "
                f"({np.degrees(s.angle_rad):.0f} deg); the projector or camera is rotated"
            )


def _check_saturation(ctx: RunContext, *images: ImageRecords) -> None:
    p = ctx.p
    for im in images:
        frac = im.gabor.saturated_fraction
        if frac > p.max_saturated_fraction:
            raise InputError(
                f"the subject is over-exposed in the {im.name} image: {100 * frac:.0f}% of the "
                "striped area is saturated; lower the exposure (or the projector brightness) and "
                "capture again"
            )
        if frac > p.warn_saturated_fraction:
            ctx.warnings.append(
                f"{100 * frac:.1f}% of the striped area in the {im.name} image is saturated and "
                "was left out"
            )
        im.saturated_stripe_fraction = frac


def _check_runs(ctx: RunContext, *images: ImageRecords) -> None:
    for im in images:
        if im.mask.runs.n_pieces == 0:
            raise ReconstructionError(
                f"no stripes found in the {im.name} image after rectification; check the "
                "calibration belongs to this rig"
            )


def _check_landmark(ctx: RunContext, *images: ImageRecords) -> None:
    p = ctx.p
    for im in images:
        lm = im.landmark
        if not lm.found or lm.confidence < p.min_landmark_confidence:
            raise ReconstructionError(
                f"landmark (the wide black stripe) not found in the {im.name} image"
                + (f" (confidence {lm.confidence:.2f})" if lm.found else "")
                + widest_gap_hint(im.mask.runs, im.rectify.inside.shape[1])
                + "; make sure the slide with the landmark is projected and the landmark falls on "
                "the torso, down its whole height (see docs/slides.md)"
            )


def _check_labels(ctx: RunContext, *images: ImageRecords) -> None:
    p = ctx.p
    for im in images:
        conf = im.labels.landmark.confidence
        if conf < p.min_landmark_confidence:
            raise ReconstructionError(
                f"landmark (the wide black stripe) not found reliably in the {im.name} image "
                f"(confidence {conf:.2f}); make sure the landmark slide is projected onto the "
                "torso"
            )
        if conf < p.warn_landmark_confidence:
            ctx.warnings.append(
                f"the landmark is weak in the {im.name} image (confidence {conf:.2f})"
            )


#: The pipeline, in order. Weights: the stages' shares of the time of 3008x2000 pairs (a lit
#: wall, dark skin, ptotic breasts; measured on 2 cores).
PIPELINE = (
    Stage("load", "Reading the pictures", 0.03, img.load),
    Stage("spectrum", "Measuring the stripes", 0.10, img.spectrum, check=_check_spectrum),
    Stage("bias", "Evening out the lighting", 0.28, img.bias),
    Stage("highpass", "Filtering the pictures", 0.02, img.highpass),
    Stage(
        "gabor",
        "Finding the striped area",
        0.05,
        img.gabor,
        check=_check_saturation,
        frees=("highpass",),
    ),
    Stage("rectify", "Aligning the two pictures", 0.08, img.rectify_image, frees=("bias", "gabor")),
    Stage("mask", "Separating black and white stripes", 0.17, img.mask, check=_check_runs),
    Stage("landmark", "Finding the landmark stripe", 0.02, img.landmark, check=_check_landmark),
    Stage(
        "labels", "Numbering the stripes", 0.03, img.labels, check=_check_labels, frees=("mask",)
    ),
    Stage("edges", "Locating the stripe edges", 0.04, img.edges),
    Stage("match", "Matching the two pictures", 0.02, pair_stages.match, on_pair=True),
    Stage(
        "pencil",
        "Checking against the projector's geometry",
        0.05,
        pair_stages.plane_check,
        on_pair=True,
    ),
    Stage(
        "gottlieb_shu", "Smoothing along the stripes", 0.02, pair_stages.gottlieb_shu, on_pair=True
    ),
    Stage("triangulate", "Computing the 3D points", 0.02, pair_stages.triangulate, on_pair=True),
    Stage("mesh", "Building the surface", 0.09, pair_stages.mesh, on_pair=True),
)

#: Stage names, in order, as reported to ``progress`` and used as ``timings`` keys.
STAGES = tuple(s.name for s in PIPELINE)
#: What each stage does, in words for the operator.
STAGE_WORDS = {s.name: s.words for s in PIPELINE}


def _grey(img_: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(img_)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a, cv2.COLOR_BGRA2GRAY if a.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim != 2:
        raise InputError(f"the {name} image has shape {a.shape}; expected a grey or colour image")
    if a.size == 0:
        raise InputError(f"the {name} image is empty")
    return a


def reconstruct(
    left: np.ndarray,
    right: np.ndarray,
    calibration: StereoCalibration,
    params: ReconstructionParams | None = None,
    progress: Progress | None = None,
    cancel: Any = None,
    debug: bool = False,
) -> Reconstruction:
    """Reconstruct the torso surface from a stereo pair of stripe images.

    Parameters
    ----------
    left, right : (M, N) or (M, N, 3) ndarray, uint8 / uint16 / float in [0, 1]
        The images as read by :func:`bctscan.io.read_image` (colour is converted to grey).
    calibration : StereoCalibration
        For this image size.
    params : ReconstructionParams, optional
    progress : callable ``(stage: str, fraction: float)``, optional
        Called before each stage (names in :data:`STAGES`, words in :data:`STAGE_WORDS`)
        with the share of the work done so far, and with ``("done", 1.0)``.
    cancel : object with ``is_set()``, optional
        Checked between stages; when set, :class:`bctscan.errors.Cancelled` is raised.
    debug : bool
        Keep each stage's image in ``Reconstruction.debug`` (uint8, ready to save).

    Returns
    -------
    Reconstruction
        ``vertices`` (V, 3) mm in the original left camera frame, ``faces`` (F, 3),
        ``timings`` (seconds per stage, both images together, and ``total`` wall time),
        ``qa``: ``stripes_left/right`` (stripes labelled), ``landmark_confidence_left/right``,
        ``period_px_left/right``, ``rows_matched_fraction``, ``points``, ``triangles``,
        ``saturated_left/right``, ``off_plane_dropped`` / ``off_plane_fraction`` (matched points
        left out by the light-plane check, :mod:`bctscan.recon._pencil`),
        ``plane_tolerance_periods``,
        ``verdict`` (``"good"`` or ``"check"``) with ``verdict_reasons``, ``warnings``
        (plain-language list).

    Raises
    ------
    InputError
        Images of different sizes, calibration for another size, black, white, blank or
        over-exposed images (saturation on the striped area), left and right swapped.
    ReconstructionError
        No stripes found, landmark not found, nothing matched.
    Cancelled
    """
    p = params or ReconstructionParams()
    t_start = time.perf_counter()
    lg, rg = _grey(left, "left"), _grey(right, "right")
    if lg.shape != rg.shape:
        raise InputError(
            f"left and right images differ in size: {lg.shape[1]}x{lg.shape[0]} vs "
            f"{rg.shape[1]}x{rg.shape[0]}"
        )
    if not isinstance(calibration, StereoCalibration):
        raise InputError(
            "calibration must be a bctscan StereoCalibration (load it with StereoCalibration.load)"
        )
    calibration.check_image_size(lg.shape[1], lg.shape[0])
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    rect = rectification(calibration, alpha=p.rectify_alpha)
    timings["rectify"] = time.perf_counter() - t0
    ctx = RunContext(p, rect, calibration, debug, max(1, p.workers // 2), [])
    L, R, pair = ImageRecords("left", lg), ImageRecords("right", rg), PairRecords()
    pool = ThreadPoolExecutor(max_workers=2) if p.workers >= 2 else None
    try:
        _run(PIPELINE, ctx, L, R, pair, pool, timings, progress, cancel)
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    report = _qa(ctx, L, R, pair)
    t = pair.triangulate
    dbg = debug_images((L, R), rect, t.matches, t.x_left, t.disparity) if debug else {}
    if progress is not None:
        progress("done", 1.0)
    timings["total"] = time.perf_counter() - t_start
    s = pair.mesh
    return Reconstruction(
        vertices=s.vertices,
        faces=s.faces,
        timings=timings,
        qa=report.as_dict(),
        params=p,
        debug=dbg,
        points=t.points,
        confidence=s.confidence,
        report=report,
    )


def _run(
    table: Sequence[Stage],
    ctx: RunContext,
    L: ImageRecords,
    R: ImageRecords,
    pair: PairRecords,
    pool: ThreadPoolExecutor | None,
    timings: dict[str, float],
    progress: Progress | None,
    cancel: Any,
) -> None:
    """Run the stages of ``table`` in order, filling the records, ``timings`` (s) and progress."""
    total = sum(s.weight for s in table)
    done = 0.0
    for stage in table:
        if cancel is not None and cancel.is_set():
            raise Cancelled(f"reconstruction cancelled before stage '{stage.name}'")
        if progress is not None:
            progress(stage.name, done / total)
        t0 = time.perf_counter()
        if stage.on_pair:
            setattr(pair, stage.name, stage.run(ctx, L, R, pair))
        else:
            if pool is not None:
                out = list(pool.map(stage.run, (ctx, ctx), (L, R)))
            else:
                out = [stage.run(ctx, im) for im in (L, R)]
            for im, rec in zip((L, R), out):
                setattr(im, stage.name, rec)
            if stage.check is not None:
                stage.check(ctx, L, R)
            if not ctx.debug:
                for name in stage.frees:
                    setattr(L, name, None)
                    setattr(R, name, None)
        timings[stage.name] = timings.get(stage.name, 0.0) + time.perf_counter() - t0
        done += stage.weight


def _qa(ctx: RunContext, L: ImageRecords, R: ImageRecords, pair: PairRecords) -> ReconstructionQA:
    """The reconstruction's own account of itself, and its verdict."""
    p, warnings = ctx.p, ctx.warnings
    chk, t, s = pair.pencil, pair.triangulate, pair.mesh
    m = t.matches
    lab = L.labels
    stripe_rows = np.unique(lab.runs.row[lab.slots != NO_SLOT]).size
    matched_rows = np.unique(m.row).size
    frac = matched_rows / max(stripe_rows, 1)
    if frac < p.warn_rows_matched_fraction:
        warnings.append(f"only {100 * frac:.0f}% of the rows with stripes were matched")
    # The verdict: a surface is only written from proven points, but a large unproven share
    # means a region is missing (or the labelling struggled): the operator should look.
    n_off = chk.dropped + t.dropped
    off_frac = n_off / max(chk.checked, 1)
    reasons = []
    if off_frac > p.check_off_plane_fraction:
        reasons.append(
            f"{100 * off_frac:.0f}% of the matched stripe points did not agree with the "
            "projector's geometry and were left out (a region could not be counted for sure); "
            "check the surface covers the breasts"
        )
        warnings.append(reasons[-1])
    if frac < p.warn_rows_matched_fraction:
        reasons.append(f"only {100 * frac:.0f}% of the rows with stripes were matched")
    for im in (L, R):
        conf = im.labels.landmark.confidence
        if conf < p.warn_landmark_confidence:
            # a weak landmark numbers fewer stripes: parts of the torso may be missing
            reasons.append(
                f"the landmark is weak in the {im.name} image (confidence {conf:.2f}): parts of "
                "the surface may be missing"
            )
        if im.saturated_stripe_fraction > p.check_saturated_fraction:
            reasons.append(
                f"{100 * im.saturated_stripe_fraction:.0f}% of the striped area in the {im.name} "
                "image is saturated and was left out; lower the exposure"
            )
    tol = chk.tolerance

    def stripes(im: ImageRecords) -> int:
        sl = im.labels.slots
        return int(np.unique(sl[sl != NO_SLOT]).size)

    conf = s.confidence
    return ReconstructionQA(
        stripes_left=stripes(L),
        stripes_right=stripes(R),
        landmark_confidence_left=round(L.labels.landmark.confidence, 3),
        landmark_confidence_right=round(R.labels.landmark.confidence, 3),
        landmark_rows_left=L.labels.landmark.n_rows,
        landmark_rows_right=R.labels.landmark.n_rows,
        period_px_left=round(L.spectrum.overall.period_px, 3),
        period_px_right=round(R.spectrum.overall.period_px, 3),
        stripe_angle_deg_left=round(float(np.degrees(L.spectrum.overall.angle_rad)), 2),
        stripe_angle_deg_right=round(float(np.degrees(R.spectrum.overall.angle_rad)), 2),
        edges_left=len(L.edges.edges),
        edges_right=len(R.edges.edges),
        matches=len(m),
        outliers_dropped=pair.gottlieb_shu.outliers,
        off_plane_dropped=n_off,
        off_plane_fraction=round(off_frac, 4),
        plane_tolerance_periods=round(float(tol), 4) if np.isfinite(tol) else None,
        confidence_median=round(float(np.median(conf)), 3) if conf.size else None,
        verdict="check" if reasons else "good",
        verdict_reasons=reasons,
        stripe_centres=int(t.n_centres),
        outline_edges_dropped=pair.match.ends_dropped,
        rows_matched_fraction=round(float(frac), 4),
        points=int(s.vertices.shape[0]),
        triangles=int(s.faces.shape[0]),
        saturated_left=round(L.load.saturated, 5),
        saturated_right=round(R.load.saturated, 5),
        calibration_id=ctx.calibration.id,
        warnings=warnings,
    )


def reconstruct_files(
    left_path: str | Path,
    right_path: str | Path,
    calib_path: str | Path | StereoCalibration,
    params: ReconstructionParams | str | Path | None = None,
    progress: Progress | None = None,
    cancel: Any = None,
    debug: bool = False,
) -> Reconstruction:
    """Reconstruct from image files and a calibration file: :func:`reconstruct` on files.

    Parameters
    ----------
    left_path, right_path : str or Path
        The stripe images (JPEG/PNG/TIFF, 8/16 bit, colour or grey; camera RAW with the
        ``raw`` extra).
    calib_path : str, Path or StereoCalibration
        The calibration's JSON file, or the calibration itself.
    params : ReconstructionParams, str or Path, optional
        The parameters, or a JSON/YAML file of them.
    progress, cancel, debug
        As for :func:`reconstruct`.

    Returns
    -------
    Reconstruction
        As :func:`reconstruct` returns it; ``timings`` also holds ``read`` (decoding the
        two files), included in ``total``.
    """
    calib = (
        calib_path
        if isinstance(calib_path, StereoCalibration)
        else StereoCalibration.load(calib_path)
    )
    if params is not None and not isinstance(params, ReconstructionParams):
        params = ReconstructionParams.load(params)
    t0 = time.perf_counter()
    left = read_image(left_path, grey=True)
    right = read_image(right_path, grey=True)
    t_read = time.perf_counter() - t0
    out = reconstruct(
        left, right, calib, params=params, progress=progress, cancel=cancel, debug=debug
    )
    out.timings["read"] = t_read
    out.timings["total"] = out.timings.get("total", 0.0) + t_read
    return out
