"""Stages 1-6, one image at a time: each stage reads earlier records and returns a frozen one.

The runner (:mod:`bctscan.recon._pipeline`) runs every stage here on both images side by
side and keeps the records in an :class:`ImageRecords`; nothing here changes a record it was
given.

Longer than the house's ~500 lines on purpose: each stage's frozen record stands beside the
stage function that makes it (CONTRIBUTING, "Add a pipeline stage"), ten of each; the
algorithms they call live in their own modules.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import cast

import cv2
import numpy as np
import scipy.fft as sfft

from bctscan.io import full_scale
from bctscan.recon._bias import bias_correct
from bctscan.recon._context import RunContext
from bctscan.recon._edges import EdgeSet, projector_edges, stripe_edges
from bctscan.recon._exposure import check_picture, linear_image
from bctscan.recon._gabor import (
    LocalStripes,
    StripeSpectrum,
    gabor_modulation,
    measure_stripes_locally,
    stripe_mask,
)
from bctscan.recon._highpass import highpass_transfer
from bctscan.recon._labels import inherit_slots, label_runs
from bctscan.recon._landmark import Landmark, confirm_landmark, find_landmark
from bctscan.recon._rectify import rectify
from bctscan.recon._runs import Runs, find_runs
from bctscan.recon._stripe_area import drop_saturated, stripe_area_masks


@dataclass(frozen=True)
class Picture:
    """Stage ``load``: the camera picture, checked.

    Attributes
    ----------
    raw : (h, w) ndarray, uint8 / uint16 / float
        Grey camera values as given.
    image : (h, w) float32 ndarray, [0, 1]
        Camera values scaled to the picture's own full scale (12-bit data in 16-bit files).
    saturated_mask : (h, w) bool ndarray
        Pixels at full scale.
    saturated : float
        Their share of the picture.
    """

    raw: np.ndarray
    image: np.ndarray
    saturated_mask: np.ndarray
    saturated: float


@dataclass(frozen=True)
class Spectrum:
    """Stage ``spectrum``: the stripes' period and tilt, overall and per tile."""

    overall: StripeSpectrum
    local: LocalStripes


@dataclass(frozen=True)
class Normalised:
    """Stage ``bias``: the picture with the stripes' local black and white levels taken out.

    Attributes
    ----------
    norm : (h, w) float32 ndarray
        Camera values, black 0 and white 1 locally.
    contrast : (h, w) float32 ndarray
        Local white minus black level (camera values).
    linear : (h, w) float32 ndarray or None
        The same normalisation in linear light (None for a linear camera: ``norm`` is linear).
    """

    norm: np.ndarray
    contrast: np.ndarray
    linear: np.ndarray | None


@dataclass(frozen=True)
class HighPassed:
    """Stage ``highpass``: the spectrum of ``norm`` (the Gabor filter multiplies it).

    Attributes
    ----------
    spectrum : (h, w // 2 + 1) complex ndarray
    image : (h, w) float32 ndarray or None
        The high-passed picture (debug runs only).
    """

    spectrum: np.ndarray
    image: np.ndarray | None


@dataclass(frozen=True)
class StripeArea:
    """Stage ``gabor``: where the stripes are.

    Attributes
    ----------
    modulation : (h, w) float32 ndarray
        Gabor modulation, best over the bank.
    response : (h, w) complex ndarray or None
        Gabor response (debug runs only).
    strict, grown : (h, w) bool ndarray
        The stripe area, and the area grown by hysteresis (None when growing is off).
    saturated_fraction : float
        Share of the stripe area that was saturated (left out).
    """

    modulation: np.ndarray
    response: np.ndarray | None
    strict: np.ndarray
    grown: np.ndarray | None
    saturated_fraction: float


@dataclass(frozen=True)
class Rectified:
    """Stage ``rectify``: everything the later stages need, in the rectified frame.

    Attributes
    ----------
    norm : (H, W) float32 ndarray
    linear : (H, W) float32 ndarray or None
    strict, grown : (H, W) bool ndarray (grown may be None)
    inside : (H, W) bool ndarray
        Where the rectified image has picture.
    strict_camera : (h, w) bool ndarray
        The strict stripe area before rectification (for the swap test).
    """

    norm: np.ndarray
    linear: np.ndarray | None
    strict: np.ndarray
    grown: np.ndarray | None
    inside: np.ndarray
    strict_camera: np.ndarray


@dataclass(frozen=True)
class Topology:
    """Stage ``mask``: black/white split and the white runs on every row.

    ``white``/``runs`` on the strict area; ``white_grown``/``runs_grown`` on the grown one.
    """

    white: np.ndarray
    runs: Runs
    white_grown: np.ndarray | None
    runs_grown: Runs | None


@dataclass(frozen=True)
class Labelled:
    """Stage ``labels``: every run's projector stripe.

    Attributes
    ----------
    runs : Runs
        The runs labelled (the grown area's when there is one).
    slots : (R,) int ndarray
        Projector stripe of each run (``NO_SLOT``: unknown).
    white, area : (H, W) bool ndarray
        The black/white split and stripe area those runs come from.
    runs_strict : Runs
        The strict area's runs (the landmark's anchors index these).
    landmark : Landmark
        With the confidence confirmed by the labels.
    """

    runs: Runs
    slots: np.ndarray
    white: np.ndarray
    area: np.ndarray
    runs_strict: Runs
    landmark: Landmark


@dataclass(frozen=True)
class Edges:
    """Stage ``edges``: sub-pixel projector edges, and the signal they were found on."""

    edges: EdgeSet
    signal: np.ndarray


class ImageRecords:
    """The records of one image so far (attributes named after the stages that made them).

    Parameters
    ----------
    name : str
        ``"left"`` or ``"right"`` (used in messages).
    grey : (H, W) ndarray
        The grey image as read.
    """

    def __init__(self, name: str, grey: np.ndarray) -> None:
        self.name = name
        self.grey = grey
        self.load: Picture | None = None
        self.spectrum: Spectrum | None = None
        self.bias: Normalised | None = None
        self.highpass: HighPassed | None = None
        self.gabor: StripeArea | None = None
        self.rectify: Rectified | None = None
        self.mask: Topology | None = None
        self.landmark: Landmark | None = None
        self.labels: Labelled | None = None
        self.edges: Edges | None = None
        #: share of the stripe area that was saturated (kept for the QA when ``gabor`` is freed)
        self.saturated_stripe_fraction = 0.0


# --------------------------------------------------------------------------- the stages --
def load(ctx: RunContext, im: ImageRecords) -> Picture:
    """Stage ``load``: check the picture (black, white, blank) and scale it to [0, 1].

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Picture
        The grey image as given and scaled, and its saturated pixels.
    """
    saturated = check_picture(im.grey, im.name)
    image = np.minimum(
        im.grey.astype(np.float32) / np.float32(full_scale(im.grey)), np.float32(1.0)
    )
    return Picture(im.grey, image, saturated, float(np.count_nonzero(saturated)) / saturated.size)


def spectrum(ctx: RunContext, im: ImageRecords) -> Spectrum:
    """Stage ``spectrum``: the stripe period and angle, overall and tile by tile.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Spectrum
        The overall stripes (``period_px`` from the parameters when set) and the tiles'.
    """
    p = ctx.p
    local = measure_stripes_locally(
        im.load.image,
        min_period_px=p.min_period_px,
        max_period_px=p.max_period_px,
        min_peak_ratio=p.min_peak_ratio,
    )
    s = local.overall
    if p.period_px is not None:
        s = StripeSpectrum(float(p.period_px), s.angle_rad, s.peak_ratio)
    return Spectrum(s, local)


def bias(ctx: RunContext, im: ImageRecords) -> Normalised:
    """Stage ``bias``: remove the illumination bias (envelopes of the stripes).

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Normalised
        The bias-corrected image (stripes 0..1), its contrast, and the linear-light image.
    """
    p, period = ctx.p, im.spectrum.overall.period_px
    norm, contrast = bias_correct(
        im.load.image,
        period,
        window_periods=p.bias_window_periods,
        smooth_periods=p.bias_smooth_periods,
    )
    linear = None
    if p.tone_curve != "linear":
        # the same normalisation in linear light, for the edges (the camera values stay the
        # basis of the stripe topology: dark skin keeps its contrast there)
        linear, _ = bias_correct(
            linear_image(im.load.raw, p.tone_curve),
            period,
            window_periods=p.bias_window_periods,
            smooth_periods=p.bias_smooth_periods,
        )
    return Normalised(norm, contrast, linear)


def highpass(ctx: RunContext, im: ImageRecords) -> HighPassed:
    """Stage ``highpass``: the FFT high-pass of the bias-corrected image.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    HighPassed
        The high-passed image (kept in debug runs) and its spectrum.
    """
    norm = im.bias.norm
    spec = sfft.rfft2(norm, workers=ctx.fft_workers)
    image = None
    if ctx.debug:
        period = im.spectrum.overall.period_px
        image = sfft.irfft2(
            spec * highpass_transfer(norm.shape, ctx.p.highpass_sigma_periods * period),
            s=norm.shape,
            workers=ctx.fft_workers,
        ).astype(np.float32)
    return HighPassed(spec, image)


def gabor(ctx: RunContext, im: ImageRecords) -> StripeArea:
    """Stage ``gabor``: the Gabor modulation and from it the stripe area.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    StripeArea
        The modulation and the strict and grown stripe areas, saturated pixels left out.
    """
    p, s = ctx.p, im.spectrum
    # the bank follows the tiles: every period and tilt measured somewhere in the image
    scales, angles = (
        s.local.bank(p.gabor_scales) if p.local_bank else (p.gabor_scales, (s.overall.angle_rad,))
    )
    modulation, response = gabor_modulation(
        im.bias.norm,
        s.overall,
        sigma_across_periods=p.gabor_sigma_across,
        sigma_along_periods=p.gabor_sigma_along,
        highpass_sigma_periods=p.highpass_sigma_periods,
        scales=scales,
        angles=angles,
        workers=ctx.fft_workers,
        spectrum=im.highpass.spectrum,
        full=ctx.debug,
    )
    strict, grown = stripe_area_masks(modulation, im.bias.contrast, s.overall.period_px, p)
    strict, grown, sat = drop_saturated(strict, grown, im.load.saturated_mask, s.overall.period_px)
    return StripeArea(modulation, response, strict, grown, sat)


def rectify_image(ctx: RunContext, im: ImageRecords) -> Rectified:
    """Stage ``rectify``: the image and its stripe areas in the rectified frame.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Rectified
        The rectified images and masks (rows of the two cameras line up).
    """
    rect, name = ctx.rect, im.name

    def mask(a: np.ndarray) -> np.ndarray:
        return rectify(a.astype(np.uint8), rect, name, interpolation=cv2.INTER_NEAREST) > 0

    area = im.gabor
    return Rectified(
        norm=rectify(im.bias.norm, rect, name, interpolation=cv2.INTER_CUBIC),
        linear=rectify(im.bias.linear, rect, name, interpolation=cv2.INTER_CUBIC)
        if im.bias.linear is not None
        else None,
        strict=mask(area.strict),
        grown=mask(area.grown) if area.grown is not None else None,
        inside=mask(np.ones(area.strict.shape, np.uint8)),
        strict_camera=area.strict,
    )


def mask(ctx: RunContext, im: ImageRecords) -> Topology:
    """Stage ``mask``: black/white split and the white runs of the rectified stripe areas.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Topology
        The white mask and its runs, for the strict and the grown area.
    """
    p, r, period = ctx.p, im.rectify, im.spectrum.overall.period_px
    # black/white split in linear light: a blurred stripe keeps its 50% duty there (in camera
    # values the black stripes thin out and vanish as the blur grows)
    topo = r.linear if r.linear is not None else r.norm

    def runs_in(area: np.ndarray) -> tuple[np.ndarray, Runs]:
        white, _ = stripe_mask(
            topo, area.astype(np.float32), threshold=0.5, smooth_px=p.topology_smooth_px
        )
        return white, find_runs(
            white,
            area,
            period,
            link_tolerance=p.link_tolerance_periods,
            spacing_tolerance=p.spacing_tolerance,
            max_gap_periods=p.max_gap_periods,
            min_piece_rows=p.min_component_rows,
            regularity=p.regularity,
            slope_tolerance=p.slope_tolerance,
        )

    white, runs = runs_in(r.strict)
    white_g, runs_g = runs_in(r.grown) if r.grown is not None else (None, None)
    return Topology(white, runs, white_g, runs_g)


def landmark(ctx: RunContext, im: ImageRecords) -> Landmark:
    """Stage ``landmark``: find the wide black landmark stripe among the runs.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Landmark
        Where the landmark lies row by row, and how sure the finder is.
    """
    p = ctx.p
    return find_landmark(
        im.mask.runs,
        min_ratio=p.landmark_min_ratio,
        max_ratio=p.landmark_max_ratio,
        min_rows=p.landmark_min_rows,
    )


def labels(ctx: RunContext, im: ImageRecords) -> Labelled:
    """Stage ``labels``: number every run's projector stripe, counting from the landmark.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Labelled
        The runs labelled (the grown area's when there is one) and the confirmed landmark.
    """
    p, t = ctx.p, im.mask
    found = cast(Landmark, im.landmark)  # the landmark stage ran before this one
    slots = label_runs(t.runs, found.anchors, consistency=p.label_consistency)
    lm = replace(found, confidence=confirm_landmark(found, slots, t.runs))
    if t.runs_grown is None:
        return Labelled(t.runs, slots, t.white, im.rectify.strict, t.runs, lm)
    # the grown stripe area (boundaries) takes its labels from the strict one; with grown
    # runs there is a grown mask and a grown rectified area
    grown_slots = inherit_slots(t.runs, slots, t.runs_grown, consistency=p.label_consistency)
    white_g, area_g = cast(np.ndarray, t.white_grown), cast(np.ndarray, im.rectify.grown)
    return Labelled(t.runs_grown, grown_slots, white_g, area_g, t.runs, lm)


def edges(ctx: RunContext, im: ImageRecords) -> Edges:
    """Stage ``edges``: the labelled sub-pixel projector edges.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    im : ImageRecords
        The image's records so far (the earlier stages' results).

    Returns
    -------
    Edges
        The edges found in linear light, and the signal they were found on.
    """
    p, r, lab = ctx.p, im.rectify, im.labels
    # edges in linear light: the bias-corrected linear image crosses 0.5 at the projector's
    # edge for any symmetric blur
    sig = r.linear if r.linear is not None else r.norm
    if p.edge_smooth_rows > 0 or p.edge_smooth_px > 0:
        sx = (
            max(p.edge_smooth_px, 0.01)
            if r.linear is not None
            else (max(p.edge_smooth_px, 1e-3) if p.edge_smooth_px > 0 else 0.01)
        )
        sig = cv2.GaussianBlur(sig, (0, 0), sigmaX=sx, sigmaY=max(p.edge_smooth_rows, 0.01))
    keep_l, keep_r = projector_edges(lab.runs, lab.slots, p.run_width_tolerance)
    return Edges(stripe_edges(sig, lab.runs, lab.slots, keep_left=keep_l, keep_right=keep_r), sig)
