"""The reconstruction pipeline (Lepoutre et al. 2014, made fast and robust).

Stages, one private module each: bias correction (``_bias``), FFT high-pass (``_highpass``),
stripe spectrum + Gabor + mask (``_gabor``), rectification (``_rectify``), landmark
(``_landmark``), runs / connectivity / labels (``_labels``), sub-pixel edges (``_edges``),
correspondence + triangulation (``_triangulate``), Gottlieb–Shu filter (``_gottlieb_shu``),
stripe-centre correspondences (``_centres``), mesh (``_mesh``); the light-plane check (``_pencil``),
stripe area (``_stripe_area``), swap test (``_swap``). The stages' records: ``_image_stages`` (one
image) and ``_pair_stages`` (the pair); the runner over the table of stages (``_pipeline``);
parameters (``_params``), QA (``_qa``), the checks of a capture before it is reconstructed
(``_capture_qa``), result (``_result``), debug images (``_debug``).
"""

from bctscan.recon._bias import bias_correct, envelopes
from bctscan.recon._capture_qa import CaptureQA, Check, check_capture, run_capture_checks
from bctscan.recon._edges import EdgeSet, stripe_edges, subpixel_crossings
from bctscan.recon._gabor import (
    StripeSpectrum,
    gabor_modulation,
    gabor_transfer,
    measure_stripes,
    stripe_mask,
)
from bctscan.recon._gottlieb_shu import filter_runs, gottlieb_shu_filter, gs_sigma
from bctscan.recon._highpass import highpass, highpass_transfer
from bctscan.recon._labels import NO_SLOT, label_runs
from bctscan.recon._landmark import Landmark, confirm_landmark, find_landmark
from bctscan.recon._mesh import add_landmark_midpoints, edge_column, grid_mesh
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._pipeline import PIPELINE, STAGE_WORDS, STAGES, reconstruct, reconstruct_files
from bctscan.recon._qa import ReconstructionQA
from bctscan.recon._rectify import Rectification, rectification, rectify
from bctscan.recon._result import Reconstruction, ply_bytes
from bctscan.recon._runs import Runs, find_runs
from bctscan.recon._triangulate import Matches, contiguous_runs, match_edges

__all__ = [
    "CaptureQA",
    "Check",
    "check_capture",
    "run_capture_checks",
    "EdgeSet",
    "Landmark",
    "confirm_landmark",
    "Matches",
    "NO_SLOT",
    "Rectification",
    "Reconstruction",
    "ReconstructionParams",
    "ReconstructionQA",
    "Runs",
    "PIPELINE",
    "STAGES",
    "STAGE_WORDS",
    "add_landmark_midpoints",
    "StripeSpectrum",
    "bias_correct",
    "contiguous_runs",
    "edge_column",
    "envelopes",
    "filter_runs",
    "find_landmark",
    "find_runs",
    "gabor_modulation",
    "gabor_transfer",
    "gottlieb_shu_filter",
    "grid_mesh",
    "gs_sigma",
    "highpass",
    "highpass_transfer",
    "label_runs",
    "match_edges",
    "measure_stripes",
    "ply_bytes",
    "reconstruct",
    "reconstruct_files",
    "rectification",
    "rectify",
    "stripe_edges",
    "stripe_mask",
    "subpixel_crossings",
]
