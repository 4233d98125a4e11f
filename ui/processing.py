"""What the processing worker runs: reconstruction, then the colour maps and contour error.

Qt-free (runs in a :class:`ui.workers.Job`). Everything comes from the library:
:func:`bctscan.recon.reconstruct` for the surface, :mod:`bctscan.assess` for distances and the
contour error, :func:`bctscan.sim.load_truth` where a virtual capture carries its ground truth.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bctscan.assess._surface_check import the

from .model import (
    CHANGE_RANGE_MM,
    WITHIN_ERROR_MM,
    ColourMap,
    ContourData,
    ResultData,
    depth_map,
)

log = logging.getLogger("bctscan_ui.processing")


@dataclass
class ProcessOutput:
    recon: Any  # bctscan.recon.Reconstruction
    view: ResultData
    metrics: dict


def _truth(capture_dir):
    if capture_dir is None or not (Path(capture_dir) / "truth" / "truth.npz").is_file():
        return None
    from bctscan.sim import load_truth

    return load_truth(capture_dir)


def contour_from(err, label: str, against: str | None = None) -> ContourData:
    """The plot data of a :class:`bctscan.assess.ContourError`: the error itself (drawn with
    its ``valid`` mask by :func:`bctscan.report.draw_contour_error`) and a summary in words
    that counts only the valid heights. ``against``: what it was compared with, in the
    label's words (default: the error's own source)."""
    from bctscan.assess import height_coverage

    against = against or the(err.source)
    valid = np.asarray(err.valid, bool)
    e = np.where(valid, np.asarray(err.error_mm, float), np.nan)  # the plot leaves gaps there
    n = int(len(valid))
    covered = (
        f"{height_coverage(err):.0%} of the torso height measured" if n else "nothing measured"
    )
    if np.isfinite(err.max_roi):
        words = (
            f"In the breast region the outline is at most {err.max_roi:.1f} mm "
            f"(on average {err.mean_roi:.1f} mm) from {against}; {covered}."
        )
    else:
        words = f"The breast region could not be measured against {against}; {covered}."
    return ContourData(np.asarray(err.height_mm), e, label, words, err.roi_range_mm, error=err)


@dataclass
class Comparison:
    """What the comparison step adds to a result: colour maps, contour error, numbers."""

    maps: list
    contour: ContourData | None
    note: str
    metrics: dict
    summary: str = ""


def reconstruct_shot(
    left, right, calibration, *, progress=None, cancel=None, params=None
) -> ProcessOutput:
    """The surface only (seconds): what the nurse needs to judge the scan."""
    from bctscan.recon import reconstruct

    t0 = time.perf_counter()
    recon = reconstruct(left, right, calibration, params=params, progress=progress, cancel=cancel)
    v, f = np.asarray(recon.vertices), np.asarray(recon.faces)
    metrics: dict = {
        "points": int(len(v)),
        "triangles": int(len(f)),
        "seconds": round(time.perf_counter() - t0, 3),
    }
    summary = f"{metrics['points']:,} points, {metrics['triangles']:,} triangles."
    warnings = list((getattr(recon, "qa", {}) or {}).get("warnings", []) or [])
    if warnings:
        summary += " Note: " + "; ".join(str(w) for w in warnings[:3])
    return ProcessOutput(
        recon, ResultData(v, f, [depth_map(v)], None, "Comparing…", summary), metrics
    )


def compare(
    vertices,
    faces,
    *,
    progress=None,
    cancel=None,
    previous=None,
    reference=None,
    side_path=None,
    side_camera=None,
    capture_dir=None,
) -> Comparison:
    """:func:`bctscan.assess.check_surface` (distances to the previous visit / a reference /
    the virtual rig's truth, and the side-view contour error), as the result view's colour
    maps and contour plot. See :func:`process_shot`."""
    from bctscan.assess import check_surface

    truth = None
    try:
        truth = _truth(capture_dir)
    except Exception:  # truth is a bonus of virtual captures; never block a result for it
        log.exception("could not read the capture's ground truth")
    found = check_surface(
        vertices,
        faces,
        previous=previous,
        reference=reference,
        truth=truth,
        side_image=side_path,
        side_camera=side_camera,
        progress=progress,
        cancel=cancel,
    )
    maps: list = []
    if found.change is not None:
        maps.append(
            ColourMap(
                f"Change since {found.previous_label}",
                found.change.signed,
                "change (mm)",
                "RdBu_r",
                symmetric=True,
                vmax=CHANGE_RANGE_MM,
                neutral=WITHIN_ERROR_MM,
            )
        )
    if found.reference is not None:
        maps.append(
            ColourMap(
                f"Distance to {found.reference_label}",
                found.reference.signed,
                "distance (mm)",
                "RdBu_r",
                symmetric=True,
                vmax=CHANGE_RANGE_MM,
                neutral=WITHIN_ERROR_MM,
            )
        )
    acc = found.accuracy
    if acc is not None and acc.errors is not None and len(acc.errors) == len(vertices):
        maps.append(
            ColourMap(
                "Error vs the true surface", np.asarray(acc.errors, float), "error (mm)", "magma"
            )
        )
    contour = None
    if found.contour is not None:
        contour = contour_from(
            found.contour,
            f"Side-view contour error vs {found.contour_against}",
            found.contour_against,
        )
    return Comparison(maps, contour, found.note, found.metrics, found.summary)


def process_shot(
    left,
    right,
    calibration,
    *,
    progress=None,
    cancel=None,
    params=None,
    previous=None,
    reference=None,
    side_path=None,
    side_camera=None,
    capture_dir=None,
) -> ProcessOutput:
    """Reconstruct a pair and prepare everything the result view shows (offline screens).

    Parameters
    ----------
    left, right : ndarray
        As read by :func:`bctscan.io.read_image`.
    calibration : StereoCalibration
    progress, cancel
        Passed to :func:`bctscan.recon.reconstruct`; ``cancel`` is checked again between the
        comparison steps.
    previous : (vertices, faces, label), optional
        An earlier visit's surface: adds a "change since" colour map (after rigid ICP).
    reference : (vertices, faces, label), optional
        A reference mesh (another scanner, the mannequin's CAD): colour map + contour error.
    side_path, side_camera : optional
        The side photograph and its :class:`bctscan.assess.SideCamera`, for the contour error.
    capture_dir : path, optional
        A virtual capture with ``truth/``: the true surface becomes the reference.
    """
    out = reconstruct_shot(
        left, right, calibration, progress=progress, cancel=cancel, params=params
    )
    cmp = compare(
        out.view.vertices,
        out.view.faces,
        progress=progress,
        cancel=cancel,
        previous=previous,
        reference=reference,
        side_path=side_path,
        side_camera=side_camera,
        capture_dir=capture_dir,
    )
    apply_comparison(out, cmp)
    return out


def apply_comparison(out: ProcessOutput, cmp: Comparison) -> None:
    out.view.maps = cmp.maps + out.view.maps
    out.view.contour, out.view.contour_note = cmp.contour, cmp.note
    out.view.summary += cmp.summary
    out.metrics.update(cmp.metrics)


# -- offline targets (run in the worker process) ---------------------------------------------
def reprocess_files(
    left_path, right_path, calib_path, params_path=None, *, progress=None, cancel=None
):
    """Reprocess an image pair from disk (the Reprocess screen)."""
    from pathlib import Path

    from bctscan.calib import StereoCalibration
    from bctscan.errors import InputError
    from bctscan.io import read_image

    params = None
    if params_path:
        from bctscan.recon import ReconstructionParams

        params = ReconstructionParams.load(params_path)
    cal = StereoCalibration.load(calib_path)
    left, right = read_image(left_path), read_image(right_path)
    if left.shape != right.shape:
        raise InputError(
            f"left and right images differ in size: {left.shape[1]}x{left.shape[0]} "
            f"vs {right.shape[1]}x{right.shape[0]}"
        )
    cal.check_image_size(left.shape[1], left.shape[0])
    folder = Path(left_path).parent
    capture_dir = folder if (folder / "capture.json").is_file() else None
    side = next((p for p in sorted(folder.glob("side.*"))), None) if capture_dir else None
    return process_shot(
        left,
        right,
        cal,
        progress=progress,
        cancel=cancel,
        params=params,
        side_path=side,
        capture_dir=capture_dir,
    )


def load_reference(path):
    from pathlib import Path

    import trimesh

    m = trimesh.load(path, process=False, force="mesh")
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64), Path(path).name


def validate_capture(
    capture_dir, calib_path=None, reference_path=None, icp=False, *, progress=None, cancel=None
) -> ProcessOutput:
    """The mannequin validation: reconstruct a capture and compare it with a reference
    (a mesh file, else the virtual capture's truth); ``calib_path`` None = calibrate from the
    capture's own chessboard views."""
    from bctscan.calib import StereoCalibration
    from bctscan.rig import CaptureFolder
    from bctscan.validate import calibrate_capture

    cf = CaptureFolder(capture_dir)
    cal = (
        calibrate_capture(capture_dir, progress=progress)
        if not calib_path
        else StereoCalibration.load(calib_path)
    )
    left, right = cf.read("left"), cf.read("right")
    reference = load_reference(reference_path) if reference_path else None
    if reference is not None and icp:
        from bctscan.assess import align_icp

        first = reconstruct_shot(left, right, cal, progress=progress, cancel=cancel)
        fit = align_icp(reference[0], first.recon.vertices, first.recon.faces)
        reference = (fit.apply(reference[0]), reference[1], reference[2] + " (ICP-aligned)")
        log.info("reference aligned by ICP: rms %.3f mm", fit.rms)
    out = process_shot(
        left,
        right,
        cal,
        progress=progress,
        cancel=cancel,
        reference=reference,
        side_path=cf.side_path,
        capture_dir=capture_dir if reference is None else None,
    )
    out.metrics["calibration_rms_px"] = float(cal.rms_px)
    run: dict[str, Any] = {"width_px": int(left.shape[1]), "height_px": int(left.shape[0])}
    meta = cf.meta.get("meta", {}) or {}
    if meta.get("scale") is not None:
        run["scale"] = float(meta["scale"])
    if meta.get("scene"):
        run["scene"] = str(meta["scene"])
    out.metrics["run"] = run
    return out


def simulate_capture(scene, out, scale=0.5, seed=0, *, progress=None, cancel=None):
    """A virtual mannequin capture (``bctscan.sim.simulate``) as a worker-process target."""
    from bctscan.sim import simulate

    return simulate(scene=scene, out=out, seed=seed, scale=scale, progress=progress)
