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

import numpy as np

from ui.result import ColourMap, ContourData, ResultData, depth_map

log = logging.getLogger("ui.processing")


@dataclass
class ProcessOutput:
    recon: object  # bctscan.recon.Reconstruction
    view: ResultData
    metrics: dict


def signed_distance(points: np.ndarray, ref_vertices: np.ndarray, ref_faces: np.ndarray) -> np.ndarray:
    """Distance (mm) from each point to a reference surface, positive towards the cameras.

    Positive: the surface now lies in front of the reference (fuller); negative: behind it
    (retraction, a defect).
    """
    from bctscan.assess import MeshQuery

    q = MeshQuery(ref_vertices, ref_faces, what="reference surface")
    cp = q.closest(np.asarray(points, np.float64))
    tri = np.asarray(ref_vertices, np.float64)[np.asarray(ref_faces)[cp.face]]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n *= np.where(n[:, 2] > 0, -1.0, 1.0)[:, None]  # normals face the cameras (-z)
    side = np.einsum("ij,ij->i", np.asarray(points) - cp.point, n)
    return np.where(side >= 0, 1.0, -1.0) * cp.distance


def _truth(capture_dir):
    if capture_dir is None or not (Path(capture_dir) / "truth" / "truth.npz").is_file():
        return None
    from bctscan.sim import load_truth

    return load_truth(capture_dir)


def contour_from(err, label: str) -> ContourData:
    return ContourData(np.asarray(err.height_mm), np.asarray(err.error_mm), label,
                       f"Contour error vs {err.source}: max {err.max_roi:.2f} mm, "
                       f"mean {err.mean_roi:.2f} mm in the breast region ({err.n_rows} rows).")


def process_shot(left, right, calibration, *, progress=None, cancel=None, params=None,
                 previous=None, reference=None, side_path=None, side_camera=None,
                 capture_dir=None) -> ProcessOutput:
    """Reconstruct a pair and prepare everything the result view shows.

    Parameters
    ----------
    left, right : ndarray
        As read by :func:`bctscan.io.read_image`.
    calibration : StereoCalibration
    progress, cancel
        Passed to :func:`bctscan.recon.reconstruct`; ``cancel`` is checked again between the
        extra steps here.
    previous : (vertices, faces, label), optional
        An earlier visit's surface: adds a "change since" colour map.
    reference : (vertices, faces, label), optional
        A reference mesh (another scanner, the mannequin's CAD): colour map + contour error.
    side_path, side_camera : optional
        The side photograph and its :class:`bctscan.assess.SideCamera`, for the contour error.
    capture_dir : path, optional
        A virtual capture with ``truth/``: the true surface becomes the reference.
    """
    from bctscan.errors import Cancelled
    from bctscan.recon import reconstruct

    def check_cancel():
        if cancel is not None and cancel.is_set():
            raise Cancelled("processing cancelled")

    t0 = time.perf_counter()
    recon = reconstruct(left, right, calibration, params=params, progress=progress, cancel=cancel)
    v, f = np.asarray(recon.vertices), np.asarray(recon.faces)
    metrics: dict = {"points": int(len(v)), "triangles": int(len(f)),
                     "seconds": round(time.perf_counter() - t0, 3)}
    maps = [depth_map(v)]
    contour, note = None, ""
    truth = None
    try:
        truth = _truth(capture_dir)
    except Exception:  # truth is a bonus of virtual captures; never block a result for it
        log.exception("could not read the capture's ground truth")
    if previous is not None:
        check_cancel()
        if progress:
            progress("compare", 0.0)
        pv, pf, label = previous
        d = signed_distance(v, pv, pf)
        maps.insert(0, ColourMap(f"Change since {label}", d, "mm", "RdBu_r", symmetric=True))
        metrics["change_median_mm"] = float(np.median(np.abs(d)))
    if reference is not None:
        check_cancel()
        rv, rf, label = reference
        d = signed_distance(v, rv, rf)
        maps.insert(0, ColourMap(f"Distance to {label}", d, "mm", "RdBu_r", symmetric=True))
    if truth is not None:
        check_cancel()
        if progress:
            progress("assess", 0.0)
        from bctscan.assess import contour_error, surface_accuracy

        d = signed_distance(v, truth.vertices, truth.faces)
        maps.insert(0, ColourMap("Error vs the true surface", d, "mm", "RdBu_r", symmetric=True))
        acc = surface_accuracy(v, truth)
        metrics["accuracy"] = acc.as_dict()
        try:
            err = contour_error(v, f, truth, reference=truth)
            contour = contour_from(err, "Side-view contour error vs the true surface")
            metrics["contour"] = err.as_dict()
        except Exception as exc:
            log.exception("contour error failed")
            note = f"Contour error not available: {exc}"
        if progress:
            progress("assess", 1.0)
    elif side_camera is not None and (reference is not None or side_path is not None):
        check_cancel()
        from bctscan.assess import contour_error

        try:
            if reference is not None:
                err = contour_error(v, f, side_camera, reference=(reference[0], reference[1]))
            else:
                from bctscan.io import read_image

                err = contour_error(v, f, side_camera, side_image=read_image(side_path))
            contour = contour_from(err, f"Side-view contour error vs {err.source}")
            metrics["contour"] = err.as_dict()
        except Exception as exc:
            log.exception("contour error failed")
            note = f"Contour error not available: {exc}"
    else:
        note = ("No side-camera calibration or reference for this scan, so no contour error."
                if side_path else "No side view or reference for this scan, so no contour error.")
    summary = (f"{metrics['points']:,} points, {metrics['triangles']:,} triangles, "
               f"computed in {metrics['seconds']:.1f} s.")
    if "accuracy" in metrics:
        a = {k: (float("nan") if x is None else x) for k, x in metrics["accuracy"].items()}
        summary += (f" Against the true surface: mean {a.get('mean', float('nan')):.2f} mm, "
                    f"95% {a.get('p95', float('nan')):.2f} mm, coverage {a.get('coverage', float('nan')):.0%}.")
    return ProcessOutput(recon, ResultData(v, f, maps, contour, note, summary), metrics)
