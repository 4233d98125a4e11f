"""The pipeline runner: sequences the stages, times them, reports progress, collects QA.

Both images go through stages 1-6 side by side (two threads: the FFTs, OpenCV and most numpy
kernels release the GIL); progress is reported and cancellation checked between stages, from
the calling thread.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np
import scipy.fft as sfft

from bctscan.calib._format import StereoCalibration
from bctscan.errors import Cancelled, InputError, ReconstructionError
from bctscan.io import read_image
from bctscan.recon._bias import bias_correct
from bctscan.recon._centres import stripe_centres
from bctscan.recon._exposure import check_picture, full_scale, linear_image
from bctscan.recon._edges import EdgeSet, stripe_edges
from bctscan.recon._gabor import LocalStripes, StripeSpectrum, gabor_modulation, measure_stripes_locally, stripe_mask
from bctscan.recon._gottlieb_shu import filter_runs
from bctscan.recon._highpass import highpass_transfer
from bctscan.recon._labels import NO_SLOT, Runs, find_runs, inherit_slots, label_runs
from bctscan.recon._landmark import Landmark, confirm_landmark, find_landmark
from bctscan.recon._mesh import add_landmark_midpoints, edge_column, grid_mesh
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._pencil import fit_pencil
from bctscan.recon._qa import ReconstructionQA
from bctscan.recon._rectify import Rectification, rectification, rectify
from bctscan.recon._result import Reconstruction
from bctscan.recon._triangulate import Matches, contiguous_runs, match_edges

Progress = Callable[[str, float], Any]

#: Stage names, in order, as reported to ``progress`` and used as ``timings`` keys.
STAGES = ("load", "spectrum", "bias", "highpass", "gabor", "rectify", "mask", "landmark",
          "labels", "edges", "match", "pencil", "gottlieb_shu", "triangulate", "mesh")


@dataclass
class _View:
    """State of one image through stages 1-6."""

    name: str
    raw: np.ndarray
    image: np.ndarray | None = None
    stripes: StripeSpectrum | None = None
    local: LocalStripes | None = None
    norm: np.ndarray | None = None
    contrast: np.ndarray | None = None
    spectrum: np.ndarray | None = None
    highpassed: np.ndarray | None = None
    modulation: np.ndarray | None = None
    response: np.ndarray | None = None
    valid: np.ndarray | None = None
    valid_g: np.ndarray | None = None
    norm_r: np.ndarray | None = None
    valid_r: np.ndarray | None = None
    white_r: np.ndarray | None = None
    white_g: np.ndarray | None = None
    runs_g: Runs | None = None
    inside_r: np.ndarray | None = None
    edge_signal: np.ndarray | None = None
    runs: Runs | None = None
    runs_strict: Runs | None = None
    landmark: Landmark | None = None
    slots: np.ndarray | None = None
    edges: EdgeSet | None = None
    saturated: float = 0.0
    saturated_mask: np.ndarray | None = None
    image_r: np.ndarray | None = None
    norm_lin: np.ndarray | None = None
    saturated_stripe_fraction: float = 0.0
    times: dict = field(default_factory=dict)


def _grey(img: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a, cv2.COLOR_BGRA2GRAY if a.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim != 2:
        raise InputError(f"the {name} image has shape {a.shape}; expected a grey or colour image")
    if a.size == 0:
        raise InputError(f"the {name} image is empty")
    return a


class _Runner:
    def __init__(self, params: ReconstructionParams, progress: Progress | None, cancel, debug: bool):
        self.p = params
        self.progress = progress
        self.cancel = cancel
        self.debug = debug
        self.timings: dict[str, float] = {}
        self.pool = ThreadPoolExecutor(max_workers=2) if params.workers >= 2 else None
        self.fft_workers = max(1, params.workers // 2)

    def stage(self, name: str, fraction: float) -> None:
        if self.cancel is not None and self.cancel.is_set():
            raise Cancelled(f"reconstruction cancelled before stage '{name}'")
        if self.progress is not None:
            self.progress(name, fraction)

    def both(self, name: str, fn, views):
        """Run ``fn(view)`` on both views (in parallel), recording stage time."""
        t0 = time.perf_counter()
        if self.pool is not None:
            list(self.pool.map(fn, views))
        else:
            for v in views:
                fn(v)
        self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0

    def timed(self, name: str, fn, *a, **k):
        t0 = time.perf_counter()
        out = fn(*a, **k)
        self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0
        return out

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True)


def reconstruct(left: np.ndarray, right: np.ndarray, calibration: StereoCalibration,
                params: ReconstructionParams | None = None, progress: Progress | None = None,
                cancel=None, debug: bool = False) -> Reconstruction:
    """Reconstruct the torso surface from a stereo pair of stripe images.

    Parameters
    ----------
    left, right : (M, N) or (M, N, 3) ndarray, uint8 / uint16 / float in [0, 1]
        The images as read by :func:`bctscan.io.read_image` (colour is converted to grey).
    calibration : StereoCalibration
        For this image size.
    params : ReconstructionParams, optional
    progress : callable ``(stage: str, fraction: float)``, optional
        Called before each stage (names in :data:`STAGES`) and with ``("done", 1.0)``.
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
        left out by the light-plane check, :mod:`bctscan.recon._pencil`), ``plane_tolerance_periods``,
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
    run = _Runner(p, progress, cancel, debug)
    try:
        return _reconstruct(run, left, right, calibration, t_start)
    finally:
        run.close()


def _reconstruct(run: _Runner, left, right, calibration: StereoCalibration, t_start: float) -> Reconstruction:
    p = run.p
    warnings: list[str] = []
    run.stage("load", 0.0)
    t0 = time.perf_counter()
    lg, rg = _grey(left, "left"), _grey(right, "right")
    if lg.shape != rg.shape:
        raise InputError(
            f"left and right images differ in size: {lg.shape[1]}x{lg.shape[0]} vs {rg.shape[1]}x{rg.shape[0]}")
    h, w = lg.shape
    if not isinstance(calibration, StereoCalibration):
        raise InputError("calibration must be a bctscan StereoCalibration (load it with StereoCalibration.load)")
    calibration.check_image_size(w, h)
    views = [_View("left", lg), _View("right", rg)]
    for v in views:
        v.saturated_mask = check_picture(v.raw, v.name)
        v.saturated = float(np.count_nonzero(v.saturated_mask)) / v.saturated_mask.size
    run.timings["load"] = time.perf_counter() - t0

    def to_float(v: _View):
        # camera values scaled to the image's own full scale (12-bit data in 16-bit files)
        v.image = np.minimum(v.raw.astype(np.float32) / np.float32(full_scale(v.raw)), np.float32(1.0))

    run.both("load", to_float, views)
    rect = run.timed("rectify", rectification, calibration, alpha=p.rectify_alpha)

    # 3a. stripe spectrum (sets the scale of everything else)
    run.stage("spectrum", 0.05)

    def spectrum(v: _View):
        v.local = measure_stripes_locally(v.image, min_period_px=p.min_period_px, max_period_px=p.max_period_px,
                                          min_peak_ratio=p.min_peak_ratio)
        s = v.local.overall
        if p.period_px is not None:
            s = StripeSpectrum(float(p.period_px), s.angle_rad, s.peak_ratio)
        v.stripes = s

    run.both("spectrum", spectrum, views)
    for v in views:
        s = v.stripes
        if not np.isfinite(s.period_px) or s.peak_ratio < p.min_peak_ratio:
            raise ReconstructionError(
                f"no stripes found in the {v.name} image (spectral peak {s.peak_ratio:.1f}x background, "
                f"need {p.min_peak_ratio:g}x); check the projector is on, shows the stripe slide and is in focus")
        if abs(np.degrees(s.angle_rad)) > p.max_stripe_tilt_deg:
            raise ReconstructionError(
                f"the stripes in the {v.name} image are not vertical ({np.degrees(s.angle_rad):.0f} deg); "
                "the projector or camera is rotated")

    # 1. bias
    run.stage("bias", 0.12)

    def bias(v: _View):
        v.norm, v.contrast = bias_correct(v.image, v.stripes.period_px, window_periods=p.bias_window_periods,
                                          smooth_periods=p.bias_smooth_periods)
        if p.tone_curve != "linear":
            # the same normalisation in linear light, for the edges (the camera values stay
            # the basis of the stripe topology: dark skin keeps its contrast there)
            v.norm_lin, _ = bias_correct(linear_image(v.raw, p.tone_curve), v.stripes.period_px,
                                         window_periods=p.bias_window_periods, smooth_periods=p.bias_smooth_periods)

    run.both("bias", bias, views)

    # 2. high-pass (its spectrum feeds the Gabor filter)
    run.stage("highpass", 0.22)

    def hp(v: _View):
        v.spectrum = sfft.rfft2(v.norm, workers=run.fft_workers)
        if run.debug:
            P = v.stripes.period_px
            v.highpassed = sfft.irfft2(v.spectrum * highpass_transfer(v.norm.shape, p.highpass_sigma_periods * P),
                                       s=v.norm.shape, workers=run.fft_workers).astype(np.float32)

    run.both("highpass", hp, views)

    # 3b. Gabor
    run.stage("gabor", 0.3)

    def gabor(v: _View):
        # the bank follows the tiles: every period and tilt measured somewhere in the image
        bank = v.local.bank(p.gabor_scales) if p.local_bank else (p.gabor_scales, (v.stripes.angle_rad,))
        v.modulation, v.response = gabor_modulation(
            v.norm, v.stripes, sigma_across_periods=p.gabor_sigma_across, sigma_along_periods=p.gabor_sigma_along,
            highpass_sigma_periods=p.highpass_sigma_periods, scales=bank[0], angles=bank[1], workers=run.fft_workers,
            spectrum=v.spectrum,
            full=run.debug)
        v.spectrum = None
        v.valid, v.valid_g = _valid_mask(v.modulation, v.contrast, v.stripes.period_px, p)
        v.valid, v.valid_g, v.saturated_stripe_fraction = _drop_saturated(
            v.valid, v.valid_g, v.saturated_mask, v.stripes.period_px)

    run.both("gabor", gabor, views)
    for v in views:
        if v.saturated_stripe_fraction > p.max_saturated_fraction:
            raise InputError(
                f"the subject is over-exposed in the {v.name} image: {100 * v.saturated_stripe_fraction:.0f}% of "
                "the striped area is saturated; lower the exposure (or the projector brightness) and capture again")
        if v.saturated_stripe_fraction > p.warn_saturated_fraction:
            warnings.append(f"{100 * v.saturated_stripe_fraction:.1f}% of the striped area in the {v.name} image "
                            "is saturated and was left out")

    # 4. rectification
    run.stage("rectify", 0.4)

    def rectify_view(v: _View):
        v.norm_r = rectify(v.norm, rect, v.name, interpolation=cv2.INTER_CUBIC)
        if v.norm_lin is not None:
            v.image_r = rectify(v.norm_lin, rect, v.name, interpolation=cv2.INTER_CUBIC)
            v.norm_lin = None
        v.valid_r = rectify(v.valid.astype(np.uint8), rect, v.name, interpolation=cv2.INTER_NEAREST) > 0
        if v.valid_g is not None:
            v.valid_g = rectify(v.valid_g.astype(np.uint8), rect, v.name, interpolation=cv2.INTER_NEAREST) > 0
        v.inside_r = rectify(np.ones(v.valid.shape, np.uint8), rect, v.name, interpolation=cv2.INTER_NEAREST) > 0
        if not run.debug:
            v.norm = v.contrast = v.modulation = None

    run.both("rectify", rectify_view, views)

    # 3c. threshold -> stripe mask (on the rectified, bias-corrected image)
    run.stage("mask", 0.48)

    def mask(v: _View):
        # black/white split in linear light: a blurred stripe keeps its 50% duty there (in
        # camera values the black stripes thin out and vanish as the blur grows)
        topo = v.image_r if v.image_r is not None else v.norm_r
        v.white_r, _ = stripe_mask(topo, v.valid_r.astype(np.float32), threshold=0.5,
                                   smooth_px=p.topology_smooth_px)
        v.runs = find_runs(v.white_r, v.valid_r, v.stripes.period_px, link_tolerance=p.link_tolerance_periods,
                           spacing_tolerance=p.spacing_tolerance, max_gap_periods=p.max_gap_periods,
                           min_piece_rows=p.min_component_rows, regularity=p.regularity,
                           slope_tolerance=p.slope_tolerance)
        if v.valid_g is not None:
            v.white_g, _ = stripe_mask(topo, v.valid_g.astype(np.float32), threshold=0.5,
                                       smooth_px=p.topology_smooth_px)
            v.runs_g = find_runs(v.white_g, v.valid_g, v.stripes.period_px, link_tolerance=p.link_tolerance_periods,
                                 spacing_tolerance=p.spacing_tolerance, max_gap_periods=p.max_gap_periods,
                                 min_piece_rows=p.min_component_rows, regularity=p.regularity,
                                 slope_tolerance=p.slope_tolerance)

    run.both("mask", mask, views)
    for v in views:
        if v.runs.n_pieces == 0:
            raise ReconstructionError(
                f"no stripes found in the {v.name} image after rectification; check the calibration belongs to this rig")

    # 5. landmark
    run.stage("landmark", 0.55)

    def landmark(v: _View):
        v.landmark = find_landmark(v.runs, min_ratio=p.landmark_min_ratio, max_ratio=p.landmark_max_ratio,
                                   min_rows=p.landmark_min_rows)

    run.both("landmark", landmark, views)
    for v in views:
        lm = v.landmark
        if not lm.found or lm.confidence < p.min_landmark_confidence:
            raise ReconstructionError(
                f"landmark (the wide black stripe) not found in the {v.name} image"
                + (f" (confidence {lm.confidence:.2f})" if lm.found else "")
                + _widest_gap_hint(v.runs, v.inside_r.shape[1])
                + "; make sure the slide with the landmark is projected and the landmark falls on the torso, "
                "down its whole height (see docs/slides.md)")

    # 6. labels and edges
    run.stage("labels", 0.6)

    def labels(v: _View):
        v.slots = label_runs(v.runs, v.landmark.anchors, consistency=p.label_consistency)

    run.both("labels", labels, views)
    for v in views:
        v.landmark.confidence = confirm_landmark(v.landmark, v.slots, v.runs)
        if v.landmark.confidence < p.min_landmark_confidence:
            raise ReconstructionError(
                f"landmark (the wide black stripe) not found reliably in the {v.name} image (confidence "
                f"{v.landmark.confidence:.2f}); make sure the landmark slide is projected onto the torso")
        if v.landmark.confidence < p.warn_landmark_confidence:
            warnings.append(f"the landmark is weak in the {v.name} image (confidence {v.landmark.confidence:.2f})")
    t0 = time.perf_counter()
    for v in views:
        if v.runs_g is not None:
            # the grown stripe area (boundaries) takes its labels from the strict one
            v.slots = inherit_slots(v.runs, v.slots, v.runs_g, consistency=p.label_consistency)
            v.runs_strict = v.runs  # the landmark's anchors index these
            v.runs, v.white_r, v.valid_r = v.runs_g, v.white_g, v.valid_g
            v.runs_g = v.white_g = v.valid_g = None
    run.timings["labels"] += time.perf_counter() - t0

    run.stage("edges", 0.67)

    def edges(v: _View):
        sig = v.norm_r
        if p.edge_smooth_rows > 0 or p.edge_smooth_px > 0:
            sig = cv2.GaussianBlur(sig, (0, 0), sigmaX=max(p.edge_smooth_px, 1e-3) if p.edge_smooth_px > 0 else 0.01,
                                   sigmaY=max(p.edge_smooth_rows, 0.01))
        if v.image_r is not None:
            # edges in linear light: the bias-corrected linear image crosses 0.5 at the
            # projector's edge for any symmetric blur
            sig = v.image_r
            if p.edge_smooth_rows > 0 or p.edge_smooth_px > 0:
                sig = cv2.GaussianBlur(sig, (0, 0), sigmaX=max(p.edge_smooth_px, 0.01),
                                       sigmaY=max(p.edge_smooth_rows, 0.01))
            v.image_r = None
        v.edge_signal = sig
        keep_l, keep_r = _edges_to_keep(v.runs, v.slots, p.run_width_tolerance)
        v.edges = stripe_edges(sig, v.runs, v.slots, keep_left=keep_l, keep_right=keep_r)

    run.both("edges", edges, views)
    L, R = views

    # 7. correspondences
    run.stage("match", 0.74)
    m = run.timed("match", match_edges, L.edges, R.edges)
    if len(m) == 0:
        raise ReconstructionError("no stripe edges could be matched between the left and right images")
    Q = rect.Q
    depth = Q[2, 3] / (Q[3, 2] * m.disparity + Q[3, 3])
    pos = float(np.mean(depth > 0))
    if pos < 0.5:
        raise InputError("left and right look swapped (the matched stripes give negative disparities); "
                         "exchange the two images or the cameras' cables")
    # Stripe ends that disagree in row after rectification suggest a swap -- but ends at an
    # occluding contour (a deep fold, a turned torso) disagree legitimately on some rigs. The
    # verdict is relative: exchanged, the pair must agree clearly better row by row.
    misalign = _end_row_misalignment(L, R)
    swap_suspect = _swapped_aligns_better(L, R, rect, p) and misalign > p.swap_end_rows * h

    if swap_suspect:
        raise InputError(
            f"left and right look swapped (the stripes' ends disagree by {misalign:.0f} rows after rectification, "
            "and less when the pictures are exchanged); exchange the two images or the cameras' cables")
    ok = (depth >= p.min_depth_mm) & (depth <= p.max_depth_mm)
    m = m.subset(ok)
    # 7b. The light-plane pencil: every correctly labelled point lies on its projector edge's
    # light plane, and all light planes share the projector axis. A check that does not use
    # the labelling: a miscounted region (a wall counted on across the silhouette, a patch
    # under the breast) is a period or more off its plane and is dropped.
    run.stage("pencil", 0.77)
    t0 = time.perf_counter()
    n_off, pencil, tol = 0, None, np.inf
    n_before_pencil = len(m)
    if p.pencil_tolerance_periods > 0 and len(m):
        pts0 = rect.triangulate(m.x_left, m.row, m.disparity)
        pencil = fit_pencil(m.edge_id, pts0, tolerance_periods=p.pencil_max_tolerance_periods,
                            max_skip=p.pencil_max_skip, min_points=p.pencil_min_points)
        if pencil is None:
            raise ReconstructionError(
                "too little of the surface was matched to check the stripe labels against the projector's "
                "geometry; make sure the torso fills the middle of both pictures and the stripes are sharp")
        res = pencil.residual_periods(m.edge_id, pts0)
        # The bound follows the data's own scatter (robust sigmas: real lenses and
        # calibrations scatter more than the virtual rig), between the two parameters.
        fin = res[np.isfinite(res)]
        sigma = 1.4826 * float(np.median(fin)) if fin.size else 0.0
        tol = float(np.clip(p.pencil_sigmas * sigma, p.pencil_tolerance_periods, p.pencil_max_tolerance_periods))
        off = ~(res <= tol)
        n_off = int(off.sum())
        m = m.subset(~off)
        if len(m) == 0:
            raise ReconstructionError("no matched stripe point agrees with the projector's geometry; "
                                      "check that the calibration belongs to this rig")
    run.timings["pencil"] = time.perf_counter() - t0

    # 8. Gottlieb–Shu along each stripe edge, per contiguous run
    run.stage("gottlieb_shu", 0.8)
    t0 = time.perf_counter()
    m, runs_id, xl_f, d_f, n_out = _filter(m, p)
    run.timings["gottlieb_shu"] = time.perf_counter() - t0

    # triangulate the filtered measurements
    run.stage("triangulate", 0.88)
    t0 = time.perf_counter()
    all_pts = rect.triangulate(xl_f, m.row, d_f)
    point_res = None
    if pencil is not None:
        # the filter must not carry a point off its light plane (it smooths along runs)
        point_res = pencil.residual_periods(m.edge_id, all_pts)
        keep = point_res <= tol
        n_off += int((~keep).sum())
        m, runs_id, xl_f, d_f, all_pts = m.subset(keep), runs_id[keep], xl_f[keep], d_f[keep], all_pts[keep]
        point_res = point_res[keep]
    sel = (m.row % p.mesh_row_step) == 0
    pts = all_pts[sel]
    col = edge_column(m.edge_id[sel])
    mrow = m.row[sel] // p.mesh_row_step
    rid = runs_id[sel]
    if _landmark_spacing_periods(L) <= p.landmark_midpoint_max_periods:
        # a vertex half-way across the landmark: on a chord of 1.5 periods the surface's
        # curvature moves it by a few hundredths of a mm; across a wider landmark, by more
        pts, col, mrow, rid = add_landmark_midpoints(pts, col, mrow, rid)
    centres, n_centres = None, 0
    if p.stripe_centres:
        # 8b. stripe centres: a correspondence half-way between neighbouring edges of a row
        c = stripe_centres(m.row[sel], m.edge_id[sel], xl_f[sel], d_f[sel], runs_id[sel],
                           max_second_diff_px=p.centre_max_second_diff_px,
                           max_x_second_diff=p.centre_max_x_second_diff)
        centres = (rect.triangulate(c.x_left, c.row, c.disparity), c.column, c.row // p.mesh_row_step)
        n_centres = len(c)
    run.timings["triangulate"] = time.perf_counter() - t0

    # 9. mesh
    run.stage("mesh", 0.93)
    t0 = time.perf_counter()
    verts, faces = grid_mesh(pts, col, mrow, rid, jump_factor=p.mesh_jump_factor, max_edge_mm=p.mesh_max_edge_mm,
                             min_component=p.mesh_min_component, centres=centres)
    run.timings["mesh"] = time.perf_counter() - t0
    if verts.shape[0] == 0:
        raise ReconstructionError("stripes were matched but no consistent surface could be built from them")
    confidence = np.zeros(0, np.float32)
    if point_res is not None and len(all_pts):
        from scipy.spatial import cKDTree

        _, nearest = cKDTree(all_pts).query(verts, k=1, workers=p.workers)
        confidence = np.clip(1.0 - point_res[nearest] / tol, 0.0, 1.0).astype(np.float32)

    # QA
    stripe_rows = np.unique(L.runs.row[L.slots != NO_SLOT]).size
    matched_rows = np.unique(m.row).size
    frac = matched_rows / max(stripe_rows, 1)
    if frac < p.warn_rows_matched_fraction:
        warnings.append(f"only {100 * frac:.0f}% of the rows with stripes were matched")
    # The verdict: a surface is only written from proven points, but a large unproven share
    # means a region is missing (or the labelling struggled): the operator should look.
    off_frac = n_off / max(n_before_pencil, 1)
    verdict_reasons = []
    if off_frac > p.check_off_plane_fraction:
        verdict_reasons.append(
            f"{100 * off_frac:.0f}% of the matched stripe points did not agree with the projector's geometry "
            "and were left out (a region could not be counted for sure); check the surface covers the breasts")
        warnings.append(verdict_reasons[-1])
    if frac < p.warn_rows_matched_fraction:
        verdict_reasons.append(f"only {100 * frac:.0f}% of the rows with stripes were matched")
    for v in views:
        if v.landmark.confidence < p.warn_landmark_confidence:
            # a weak landmark numbers fewer stripes: parts of the torso may be missing
            verdict_reasons.append(f"the landmark is weak in the {v.name} image (confidence "
                                   f"{v.landmark.confidence:.2f}): parts of the surface may be missing")
        if v.saturated_stripe_fraction > p.check_saturated_fraction:
            verdict_reasons.append(f"{100 * v.saturated_stripe_fraction:.0f}% of the striped area in the {v.name} "
                                   "image is saturated and was left out; lower the exposure")
    report = ReconstructionQA(
        stripes_left=int(np.unique(L.slots[L.slots != NO_SLOT]).size),
        stripes_right=int(np.unique(R.slots[R.slots != NO_SLOT]).size),
        landmark_confidence_left=round(L.landmark.confidence, 3),
        landmark_confidence_right=round(R.landmark.confidence, 3),
        landmark_rows_left=L.landmark.n_rows,
        landmark_rows_right=R.landmark.n_rows,
        period_px_left=round(L.stripes.period_px, 3),
        period_px_right=round(R.stripes.period_px, 3),
        stripe_angle_deg_left=round(float(np.degrees(L.stripes.angle_rad)), 2),
        stripe_angle_deg_right=round(float(np.degrees(R.stripes.angle_rad)), 2),
        edges_left=len(L.edges),
        edges_right=len(R.edges),
        matches=len(m),
        outliers_dropped=int(n_out),
        off_plane_dropped=n_off,
        off_plane_fraction=round(off_frac, 4),
        plane_tolerance_periods=round(float(tol), 4) if np.isfinite(tol) else None,
        confidence_median=round(float(np.median(confidence)), 3) if confidence.size else None,
        verdict="check" if verdict_reasons else "good",
        verdict_reasons=verdict_reasons,
        stripe_centres=int(n_centres),
        rows_matched_fraction=round(float(frac), 4),
        points=int(verts.shape[0]),
        triangles=int(faces.shape[0]),
        saturated_left=round(L.saturated, 5),
        saturated_right=round(R.saturated, 5),
        calibration_id=calibration.id,
        warnings=warnings,
    )
    dbg = _debug_images(views, rect, m, xl_f, d_f) if run.debug else {}
    run.stage("done", 1.0)
    run.timings["total"] = time.perf_counter() - t_start
    return Reconstruction(vertices=verts, faces=faces, timings=dict(run.timings), qa=report.as_dict(), params=p,
                          debug=dbg, points=all_pts, confidence=confidence, report=report)


def _valid_mask(modulation: np.ndarray, contrast: np.ndarray, period_px: float,
                p: ReconstructionParams) -> tuple[np.ndarray, np.ndarray | None]:
    """Stripe pixels (strict, grown): modulation above the threshold, and grown by hysteresis.

    The Gabor window straddles the torso's outline, a shadow's edge or the fold under the
    breast, so the modulation of good stripes fades within about a period of every boundary
    (most of all where the stripes are compressed, on surfaces turned away from one camera).
    Pixels above the lower threshold within ``modulation_grow_periods`` (along rows and columns:
    a square neighbourhood) of a strong pixel are kept in the grown mask (None when off),
    whose runs take their labels from the strict mask's
    (:func:`bctscan.recon._labels.inherit_slots`): counting on the grown mask itself lets a
    doubtful boundary run break the count of whole stripes.
    """
    lit = contrast >= p.min_contrast
    # Relative to what this image's stripes reach: on real, textured skin and through a
    # camera's sharpening the modulation of good stripes is lower than on the virtual rig.
    thr, low = p.modulation_threshold, p.modulation_low_threshold
    sample = modulation[::4, ::4][lit[::4, ::4]]
    if sample.size:
        reach = float(np.percentile(sample, 90))
        scale = min(1.0, max(p.modulation_floor / thr, 0.5 * reach / thr))
        thr, low = thr * scale, low * scale
    strong = (modulation >= thr) & lit
    if p.modulation_grow_periods <= 0 or low >= thr:
        return strong, None
    r = max(1, int(round(p.modulation_grow_periods * period_px)))
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))  # separable: fast
    near = cv2.dilate(strong.view(np.uint8), k) > 0
    return strong, strong | (near & lit & (modulation >= low))


def _drop_saturated(valid: np.ndarray, valid_g: np.ndarray | None, saturated: np.ndarray, period_px: float):
    """Take saturated pixels (and half a period around them) out of the stripe area.

    Returns the two masks and the share of the stripe area that was saturated.
    """
    if not saturated.any():
        return valid, valid_g, 0.0
    r = max(1, int(round(0.5 * period_px)))
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))
    near = cv2.dilate(saturated.view(np.uint8), k) > 0
    area = valid_g if valid_g is not None else valid
    # saturated pixels touching the stripe area: clipped stripes (the flat white of a lamp or
    # a box away from the stripes does not count)
    sat_in = near & (cv2.dilate(area.view(np.uint8), k) > 0)
    frac = float(np.count_nonzero(sat_in)) / max(int(np.count_nonzero(area | sat_in)), 1)
    return valid & ~near, (valid_g & ~near) if valid_g is not None else None, frac


def _edges_to_keep(runs: Runs, slots: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Which runs' left and right edges are projector edges, judged by the run's width.

    In linear light every white stripe is the same share of its period (0.5 for this
    project's slide). A run much wider or narrower is a stripe merged with another
    surface's at an outline (a lit wall right behind the torso's side) or cut by the outline
    or a shadow: the edge on that side is not the projector's, and is off by a fraction of a
    period -- millimetres of depth. The edge facing a regular labelled neighbour (the next
    slot, a period away) is kept; the other is dropped.

    Returns
    -------
    keep_left, keep_right : (R,) bool ndarray
    """
    R = len(runs)
    keep_l = np.ones(R, bool)
    keep_r = np.ones(R, bool)
    lab = slots != NO_SLOT
    if tolerance <= 0 or lab.sum() < 100:
        return keep_l, keep_r
    share = (runs.end - runs.start).astype(np.float32) / runs.period
    duty = float(np.median(share[lab]))
    odd = lab & (np.abs(share - duty) > tolerance)
    if not odd.any():
        return keep_l, keep_r
    same = runs.same_row_next
    nxt_ok = np.zeros(R, bool)  # the next run on the row is the next slot, about a period on
    i = np.flatnonzero(same[:-1])
    q = (runs.centre[i + 1] - runs.centre[i]) / runs.period[i]
    nxt_ok[i] = lab[i] & lab[i + 1] & (slots[i + 1] - slots[i] == 1) & (np.abs(q - 1) < 0.3)
    prv_ok = np.zeros(R, bool)
    prv_ok[1:] = nxt_ok[:-1]
    keep_l[odd] = prv_ok[odd] & ~nxt_ok[odd]  # regular on the left only: cut or merged on the right
    keep_r[odd] = nxt_ok[odd] & ~prv_ok[odd]
    return keep_l, keep_r


def _widest_gap_hint(runs: Runs, width: int) -> str:
    """Where to look when no landmark was found: the widest black gap between stripes."""
    same = runs.same_row_next & runs.gap_valid
    if not same.any():
        return ""
    i = np.flatnonzero(same)
    q = (runs.centre[i + 1] - runs.centre[i]) / runs.period[i]
    order = np.argsort(q)[::-1][: max(1, i.size // 200)]  # the widest half-percent
    col = float(np.median(0.5 * (runs.end[i[order]] + runs.start[i[order] + 1])))
    return (f"; the widest gaps between stripes there are {float(np.median(q[order])):.1f} periods centre to centre, "
            f"{100 * col / max(width, 1):.0f}% across the rectified picture (across the landmark of bctscan's slide it is 2 or more)")


def _landmark_spacing_periods(v: _View) -> float:
    """Median run spacing across the landmark, in stripe periods (2 for this project's slide)."""
    a = v.landmark.anchors
    if a.size == 0:
        return float("nan")
    runs = v.runs_strict if v.runs_strict is not None else v.runs
    return float(np.median((runs.centre[a + 1] - runs.centre[a]) / runs.period[a]))


def _row_profile_agreement(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised correlation, at zero lag, of how two rectified masks change from row to row.

    Summed over all columns, a mask's row profile does not depend on the disparity; where the
    striped area starts and ends (shoulders, the breasts' lower edges, the slide's edges) it
    changes, and after a correct rectification it changes on the same rows in both images.
    """
    pa = np.diff(a.mean(1, dtype=np.float64))
    pb = np.diff(b.mean(1, dtype=np.float64))
    pa = np.convolve(pa, np.ones(5) / 5, mode="same")
    pb = np.convolve(pb, np.ones(5) / 5, mode="same")
    den = np.sqrt((pa @ pa) * (pb @ pb))
    return float(pa @ pb / den) if den > 0 else 0.0


def _swapped_aligns_better(L: _View, R: _View, rect: Rectification, p: ReconstructionParams) -> bool:
    """Whether the pair rectified the other way round agrees better row by row (a swap)."""
    sl, sr = L.valid, R.valid  # the unrectified stripe areas
    if sl is None or sr is None:
        return True
    as_given = _row_profile_agreement(L.valid_r, R.valid_r)
    swapped = _row_profile_agreement(rectify(sr.astype(np.uint8), rect, "left", interpolation=cv2.INTER_NEAREST) > 0,
                                     rectify(sl.astype(np.uint8), rect, "right", interpolation=cv2.INTER_NEAREST) > 0)
    # exchanged, the pair must agree well in its own right (views 60 degrees apart agree
    # poorly either way round: no evidence of a swap) and clearly better than as given
    return swapped > p.swap_min_agreement and swapped > as_given + p.swap_agreement_margin


def _end_row_misalignment(L: _View, R: _View) -> float:
    """Median row difference of the top and bottom ends of the same stripe edge in both images.

    After a correct rectification a stripe that ends at a physical boundary (the torso's
    outline, a shadow, the slide's edge) ends on the same row in both images; with the images
    swapped each is warped by the other camera's rectification and the ends drift apart
    (keystone). Ends touching the border of the rectified image are ignored.
    """
    ends = []
    for v in (L, R):
        e = v.edges
        order = np.lexsort((e.row, e.edge_id))
        ids, rows, xs = e.edge_id[order], e.row[order], e.x[order]
        u, first = np.unique(ids, return_index=True)
        last = np.r_[first[1:] - 1, ids.size - 1]
        h, w = v.inside_r.shape
        out = {}
        for k, (a, b) in zip(u.tolist(), zip(first.tolist(), last.tolist())):
            ra, rb = int(rows[a]), int(rows[b])
            ca, cb = int(np.clip(round(xs[a]), 0, w - 1)), int(np.clip(round(xs[b]), 0, w - 1))
            top_ok = ra >= 3 and v.inside_r[ra - 3, ca]
            bot_ok = rb <= h - 4 and v.inside_r[rb + 3, cb]
            out[k] = (ra if top_ok else None, rb if bot_ok else None)
        ends.append(out)
    diffs = []
    for k in set(ends[0]) & set(ends[1]):
        for j in (0, 1):
            a, b = ends[0][k][j], ends[1][k][j]
            if a is not None and b is not None:
                diffs.append(abs(a - b))
    return float(np.median(diffs)) if len(diffs) >= 10 else 0.0


def _filter(m: Matches, p: ReconstructionParams):
    """Split at disparity jumps, Gottlieb–Shu filter x_left and disparity, drop outliers, refilter."""
    n_out = 0
    for it in range(2):
        d = m.disparity
        split = np.zeros(len(m), bool)
        if len(m) > 1:
            split[1:] = np.abs(np.diff(d)) > p.jump_px
        rid = contiguous_runs(m.edge_id, m.row, split)
        cnt = np.bincount(rid)
        keep = cnt[rid] >= p.gs_min_run
        m = m.subset(keep)
        rid = contiguous_runs(m.edge_id, m.row, split[keep])
        vals = np.stack([m.x_left, m.disparity], 1)
        f = filter_runs(vals, rid, bandwidth=p.gs_bandwidth)
        if it == 1:
            break
        bad = np.abs(f[:, 1] - vals[:, 1]) > p.outlier_px
        if not bad.any():
            break
        n_out += int(bad.sum())
        m = m.subset(~bad)
    if p.trim_rows > 0 and len(m):
        # The first/last rows of a run sit on a boundary (the torso's outline, a fold, a
        # shadow) where blur mixes two surfaces: drop them.
        idx = np.arange(rid.size)
        first = np.r_[0, np.flatnonzero(np.diff(rid)) + 1]
        last = np.r_[first[1:] - 1, rid.size - 1]
        pos = idx - first[rid]
        to_end = last[rid] - idx
        keep = (pos >= p.trim_rows) & (to_end >= p.trim_rows)
        m, rid, f = m.subset(keep), rid[keep], f[keep]
    return m, rid, f[:, 0], f[:, 1], n_out


def _u8(a: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    a = np.asarray(a, np.float32)
    fin = np.isfinite(a)
    if lo is None or hi is None:
        vals = a[fin]
        lo, hi = (np.percentile(vals, [1, 99]) if vals.size else (0.0, 1.0))
    out = np.clip((a - lo) / max(hi - lo, 1e-9), 0, 1) * 255
    return np.where(fin, out, 0).astype(np.uint8)


def _debug_images(views, rect: Rectification, m: Matches, xl_f, d_f) -> dict:
    out = {}
    for v in views:
        out[f"1_bias_{v.name}"] = _u8(v.norm, 0.0, 1.0)
        if v.highpassed is not None:
            out[f"2_highpass_{v.name}"] = _u8(v.highpassed)
        if v.response is not None:
            out[f"3_gabor_{v.name}"] = _u8(v.response.real)
        out[f"3_modulation_{v.name}"] = _u8(v.modulation, 0.0, 1.2)
        out[f"3_mask_{v.name}"] = (v.white_r.astype(np.uint8) * 255)
    # rectified pair with labelled stripes: colour by slot
    pair = []
    for v in views:
        g = _u8(v.norm_r, 0.0, 1.0)
        img = cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)
        lab = v.slots != NO_SLOT
        hue = ((v.slots[lab].astype(np.int64) * 37) % 180).astype(np.uint8)
        col = cv2.cvtColor(np.stack([hue, np.full_like(hue, 255), np.full_like(hue, 255)], -1)[None], cv2.COLOR_HSV2BGR)[0]
        r, s, e = v.runs.row[lab], v.runs.start[lab], v.runs.end[lab]
        paint = np.zeros(img.shape[:2], np.int32)
        np.add.at(paint, (r, s), 1)
        np.add.at(paint, (r, np.minimum(e, img.shape[1] - 1)), -1)
        inside = np.cumsum(paint, 1) > 0
        cmap = np.zeros_like(img)
        cmap[r, s] = col
        # propagate run colour along the run
        idx = np.where(cmap.any(-1), np.arange(img.shape[1])[None, :], 0)
        np.maximum.accumulate(idx, axis=1, out=idx)
        fill = np.take_along_axis(cmap, idx[..., None].repeat(3, -1), 1)
        img[inside] = (0.5 * img[inside] + 0.5 * fill[inside]).astype(np.uint8)
        if v.landmark.found:
            for rr, cc in zip(v.landmark.rows[::4], v.landmark.column[::4]):
                img[rr, max(0, int(cc) - 1):int(cc) + 2] = (0, 0, 255)
        pair.append(img)
    out["5_rectified_pair_labelled"] = np.concatenate(pair, 1)
    # depth map on the rectified left grid (interpolated between edges along rows)
    h, w = views[0].norm_r.shape
    depth = np.full((h, w), np.nan, np.float32)
    Q = rect.Q
    z = Q[2, 3] / (Q[3, 2] * d_f + Q[3, 3])
    order = np.lexsort((xl_f, m.row))
    rows, xs, zs = m.row[order], xl_f[order], z[order]
    bounds = np.flatnonzero(np.diff(rows)) + 1
    for s, e in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [rows.size]])):
        if e - s < 2:
            continue
        r = rows[s]
        c0, c1 = int(np.ceil(xs[s])), int(np.floor(xs[e - 1]))
        if c1 <= c0:
            continue
        cc = np.arange(c0, c1 + 1)
        zz = np.interp(cc, xs[s:e], zs[s:e])
        gap = np.interp(cc, xs[s:e], np.concatenate([np.diff(xs[s:e]), [0]]))
        zz[gap > 60] = np.nan
        depth[r, cc] = zz
    u = _u8(depth)
    col = cv2.applyColorMap(u, cv2.COLORMAP_TURBO)
    col[~np.isfinite(depth)] = 0
    out["7_depth_map"] = col
    return out


def reconstruct_files(left_path: str | Path, right_path: str | Path, calib_path: str | Path | StereoCalibration,
                      params: ReconstructionParams | str | Path | None = None, progress: Progress | None = None,
                      cancel=None, debug: bool = False) -> Reconstruction:
    """:func:`reconstruct` from image files (JPEG/PNG/TIFF, 8/16 bit, colour/grey) and a
    calibration file (or object); ``params`` may be a model or a JSON/YAML file."""
    calib = calib_path if isinstance(calib_path, StereoCalibration) else StereoCalibration.load(calib_path)
    if params is not None and not isinstance(params, ReconstructionParams):
        params = ReconstructionParams.load(params)
    t0 = time.perf_counter()
    left = read_image(left_path, grey=True)
    right = read_image(right_path, grey=True)
    t_read = time.perf_counter() - t0
    out = reconstruct(left, right, calib, params=params, progress=progress, cancel=cancel, debug=debug)
    out.timings["read"] = t_read
    out.timings["total"] = out.timings.get("total", 0.0) + t_read
    return out
