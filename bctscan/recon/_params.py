"""``ReconstructionParams``: every tunable of the pipeline in one frozen, validated model.

Lengths that scale with the stripe pattern are given in *stripe periods* (measured from each
image's spectrum), so one parameter set serves any rig, distance and resolution.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from bctscan._models import FrozenModel, load_model
from bctscan.constants import MAX_SATURATED_FRACTION

#: Schema of a reconstruction parameter file; raised when a field changes meaning or is removed.
PARAMS_SCHEMA_VERSION = 1


class ReconstructionParams(FrozenModel):
    """Parameters of :func:`bctscan.recon.reconstruct` (saved with every result).

    Examples
    --------
    >>> p = ReconstructionParams(gs_bandwidth=0.5)
    >>> p.gs_bandwidth
    0.5
    """

    schema_version: int = Field(PARAMS_SCHEMA_VERSION, description="schema of this parameter set")

    # --- stripe spectrum (stage 3 measurement; also sets the scale of stages 1-6)
    period_px: float | None = Field(
        None, ge=4.0, le=400.0, description="force the stripe period (camera px); None = measure"
    )
    min_period_px: float = Field(5.0, ge=3.0, description="shortest stripe period searched, px")
    max_period_px: float = Field(120.0, le=1000.0, description="longest stripe period searched, px")
    max_stripe_tilt_deg: float = Field(
        40.0,
        gt=0.0,
        le=80.0,
        description=(
            "stripes tilted more than this from vertical: the projector or camera is rotated"
        ),
    )
    min_peak_ratio: float = Field(
        8.0, gt=1.0, description="spectral peak / background below which 'no stripes' is declared"
    )

    # --- 1. bias correction (envelope normalisation)
    bias_window_periods: float = Field(
        2.2,
        ge=1.6,
        le=6.0,
        description="running max/min window; must span the landmark (1.5 periods)",
    )
    bias_smooth_periods: float = Field(1.0, ge=0.2, le=6.0, description="envelope smoothing")
    min_contrast: float = Field(
        0.008,
        ge=0.0,
        lt=0.5,
        description=(
            "white-black envelope gap (fraction of full scale) below which a pixel is unlit"
        ),
    )
    max_saturated_fraction: float = Field(
        MAX_SATURATED_FRACTION,
        gt=0.0,
        le=1.0,
        description="share of the striped area (the subject) that may be "
        "saturated; saturated pixels are left out, a pair with more is refused",
    )
    warn_saturated_fraction: float = Field(
        0.002,
        ge=0.0,
        le=1.0,
        description="the QA notes saturation on more than this share of the striped area",
    )
    check_saturated_fraction: float = Field(
        0.02,
        ge=0.0,
        le=1.0,
        description="verdict 'check' when more than this share of the striped area is saturated",
    )
    tone_curve: Literal["srgb", "gamma2.2", "linear"] = Field(
        "srgb",
        description=(
            "the cameras' tone curve, undone before anything is measured (edges in linear light)"
        ),
    )

    # --- 2. high-pass
    highpass_sigma_periods: float = Field(
        1.0,
        gt=0.1,
        le=20.0,
        description="spatial sigma of the Gaussian low-pass subtracted, periods",
    )

    # --- 3. Gabor + threshold
    gabor_scales: tuple[float, ...] = Field(
        (0.35, 0.5, 0.7, 1.0, 1.4, 2.0),
        min_length=1,
        description="filter bank frequencies, multiples of the measured "
        "one: stripes compress on skin turning away and stretch up to ~3x where it faces a camera "
        "at a steep angle",
    )
    local_bank: bool = Field(
        True,
        description=(
            "widen the Gabor bank to every stripe period and tilt measured in the image's tiles"
        ),
    )
    gabor_sigma_across: float = Field(
        0.6, gt=0.2, le=5.0, description="Gabor sigma across stripes, periods"
    )
    gabor_sigma_along: float = Field(
        1.5, gt=0.2, le=10.0, description="Gabor sigma along stripes, periods"
    )
    modulation_threshold: float = Field(
        0.30,
        gt=0.0,
        lt=1.0,
        description=(
            "stripe modulation (Gabor amplitude of the normalised image, 1 = ideal) below which a "
            "pixel is not stripes"
        ),
    )

    modulation_floor: float = Field(
        0.12,
        gt=0.0,
        lt=1.0,
        description="the modulation thresholds scale down (to half the 90th percentile of the "
        "image's modulation) for images whose stripes are weak, never below this",
    )
    modulation_low_threshold: float = Field(
        0.15,
        gt=0.0,
        lt=1.0,
        description=(
            "hysteresis: pixels down to this modulation are stripes too when within "
            "modulation_grow_periods of one above modulation_threshold (boundaries)"
        ),
    )
    modulation_grow_periods: float = Field(
        1.0,
        ge=0.0,
        le=5.0,
        description="how far (periods) the hysteresis grows the stripe area (0 = off)",
    )

    # --- 4. rectification
    rectify_alpha: float = Field(
        -1.0, ge=-1.0, le=1.0, description="cv2.stereoRectify alpha (-1 = default)"
    )

    # --- 5. landmark
    landmark_min_ratio: float = Field(
        2.0, gt=1.0, description="landmark black width / normal black width, lower bound"
    )
    landmark_max_ratio: float = Field(
        40.0,
        gt=1.0,
        description=(
            "landmark black width / normal black width (as thresholded: narrow black stripes look "
            "narrower still), upper bound"
        ),
    )
    landmark_min_rows: int = Field(20, ge=1, description="rows of landmark needed to trust it")
    min_landmark_confidence: float = Field(
        0.2, ge=0.0, le=1.0, description="below this the landmark is not found"
    )
    warn_landmark_confidence: float = Field(
        0.6, ge=0.0, le=1.0, description="below this the QA warns of a weak landmark"
    )
    landmark_midpoint_max_periods: float = Field(
        2.6,
        gt=1.0,
        description=(
            "a vertex is added half-way across the landmark only when the run spacing across it "
            "is at most this (periods): across a wider one the chord leaves the curved skin"
        ),
    )

    # --- 6. edges and labels
    topology_smooth_px: float = Field(
        1.2, ge=0.0, le=10.0, description="Gaussian sigma before the stripe/black mask, px"
    )
    edge_smooth_px: float = Field(
        0.0, ge=0.0, le=5.0, description="horizontal Gaussian sigma of the edge signal, px"
    )
    edge_smooth_rows: float = Field(
        1.0, ge=0.0, le=10.0, description="vertical Gaussian sigma of the edge signal, rows"
    )
    link_tolerance_periods: float = Field(
        0.3, gt=0.0, le=1.0, description="max stripe shift between rows that still links them"
    )
    spacing_tolerance: float = Field(
        0.28,
        gt=0.0,
        lt=0.5,
        description="max |gap/period - round(gap/period)| for counting across a gap",
    )
    max_gap_periods: int = Field(
        1,
        ge=1,
        le=4,
        description=(
            "count across at most this many periods (1 = only neighbours, 2 = also across one "
            "hidden stripe: riskier at occluding contours)"
        ),
    )
    regularity: float = Field(
        0.4, gt=0.0, lt=1.0, description="max relative period change around a gap counted across"
    )
    slope_tolerance: float = Field(
        0.2,
        gt=0.0,
        description="max slope difference (columns/row) of neighbouring stripes counted across",
    )
    run_width_tolerance: float = Field(
        0.2,
        ge=0.0,
        lt=0.5,
        description="a white run whose width differs from the image's median white share of "
        "the period by more than this (periods) gives no edges: merged with another surface or "
        "cut (0 = off)",
    )
    min_component_rows: int = Field(
        6, ge=1, description="stripe pieces shorter than this (rows) are dropped"
    )
    label_consistency: float = Field(
        0.9,
        gt=0.5,
        le=1.0,
        description="share of counting evidence a stripe's label must agree with",
    )

    # --- 7. correspondence / triangulation
    end_width_tolerance: float = Field(
        0.15,
        ge=0.0,
        lt=1.0,
        description="at either end of a row's matched edges (an outline), drop the outer edge "
        "when the left/right width ratio of its half-stripe differs by more than this share from "
        "the ratio extrapolated from the next two (the edge lies on another surface in one "
        "picture; 0 = off)",
    )
    swap_end_rows: float = Field(
        0.006,
        gt=0.0,
        description=(
            "stripe ends misaligned by more than this fraction of the height: left/right swapped"
        ),
    )
    pencil_tolerance_periods: float = Field(
        0.12,
        ge=0.0,
        lt=0.5,
        description="drop points further than this (stripe periods, as an angle about the "
        "projector axis) from their projector edge's light plane, or 8 robust sigmas of all "
        "points' distances when larger (up to pencil_max_tolerance_periods); a miscounted stripe "
        "is >= 0.5 period off (0 = off)",
    )
    pencil_max_tolerance_periods: float = Field(
        0.25,
        gt=0.0,
        lt=0.5,
        description="upper bound of the light-plane tolerance, periods; also the tolerance "
        "for an edge to continue the light-plane model",
    )
    pencil_max_skip: int = Field(
        6,
        ge=0,
        le=20,
        description=(
            "edges in a row that may be missing or off the light-plane model before it stops"
        ),
    )
    pencil_min_points: int = Field(
        40, ge=10, description="points an edge needs for its own light plane"
    )
    pencil_sigmas: float = Field(
        8.0,
        gt=1.0,
        le=50.0,
        description="the light-plane tolerance is this many robust sigmas of all points' "
        "distances (periods), within the two bounds above",
    )
    check_off_plane_fraction: float = Field(
        0.1,
        gt=0.0,
        le=1.0,
        description="verdict 'check' when more than this share of the matched points was off "
        "its light plane",
    )
    swap_min_agreement: float = Field(
        0.8,
        gt=0.0,
        le=1.0,
        description="a pair is called swapped only if, exchanged, its rectified stripe areas "
        "agree row by row at least this well (normalised correlation) ...",
    )
    swap_agreement_margin: float = Field(
        0.03, ge=0.0, le=1.0, description="... and by this much better than as given"
    )
    min_depth_mm: float = Field(100.0, gt=0.0)
    max_depth_mm: float = Field(10000.0, gt=0.0)

    warn_rows_matched_fraction: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="the QA warns (verdict 'check') when fewer of the striped rows were matched",
    )

    # --- 8. Gottlieb–Shu filter
    gs_bandwidth: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description="sigma reaches 0 at this fraction of the Nyquist mode (1 = paper)",
    )
    jump_px: float = Field(
        2.0, gt=0.0, description="a disparity step this large (px) between rows ends a run"
    )
    gs_min_run: int = Field(8, ge=2, description="runs shorter than this (rows) are dropped")
    trim_rows: int = Field(
        3, ge=0, le=50, description="rows dropped at both ends of every run (boundary blur)"
    )
    outlier_px: float = Field(
        0.8,
        gt=0.0,
        description="drop edges whose disparity is this far (px) from the filtered stripe",
    )

    # --- 8b. stripe centres
    stripe_centres: bool = Field(
        True,
        description=(
            "add a correspondence half-way between neighbouring edges of a row (interpolated, "
            "cubic in the slide coordinate): halves the vertex spacing across stripes"
        ),
    )
    centre_max_second_diff_px: float = Field(
        1.0,
        gt=0.0,
        description=(
            "no centre where the disparity's change per edge spacing differs by more than this "
            "(px) either side: a depth jump"
        ),
    )
    centre_max_x_second_diff: float = Field(
        0.35,
        gt=0.0,
        description=(
            "no centre where the edge spacing (left image) changes by more than this fraction "
            "either side"
        ),
    )

    # --- 9. mesh
    mesh_row_step: int = Field(2, ge=1, le=32, description="use every n-th row as a mesh row")
    mesh_jump_factor: float = Field(
        4.0, gt=1.0, description="an edge this many times longer than expected is a discontinuity"
    )
    mesh_max_edge_mm: float = Field(
        15.0, gt=0.0, description="no triangle edge longer than this, mm"
    )
    mesh_min_component: int = Field(
        200, ge=0, description="connected pieces with fewer vertices are dropped"
    )

    # --- execution
    workers: int = Field(2, ge=1, le=64, description="threads for FFTs and the two images")

    @model_validator(mode="after")
    def _consistent(self) -> ReconstructionParams:
        if self.min_period_px >= self.max_period_px:
            raise ValueError("min_period_px must be smaller than max_period_px")
        if self.landmark_min_ratio >= self.landmark_max_ratio:
            raise ValueError("landmark_min_ratio must be smaller than landmark_max_ratio")
        if self.min_depth_mm >= self.max_depth_mm:
            raise ValueError("min_depth_mm must be smaller than max_depth_mm")
        return self

    @classmethod
    def load(cls, path: str | Path) -> ReconstructionParams:
        """Read from JSON or YAML, with a message naming the file on any error.

        Parameters
        ----------
        path : path

        Returns
        -------
        ReconstructionParams

        Raises
        ------
        InputError
            Missing or unreadable file, not JSON/YAML, or a field out of range (named).
        """
        return load_model(cls, path, what="reconstruction parameters")
