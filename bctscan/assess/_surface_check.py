"""One surface check for every caller.

The change since a previous visit, the distance to a reference, the accuracy against a known
true surface, and the side-view contour error.

The desktop app (result screen, mannequin validation), the command line's validation run and
batch reprocessing all call :func:`check_surface`, so the same surface gives the same numbers
and the same sentence wherever it is checked. The true surface of a virtual capture is passed
in (``bctscan.sim.load_truth``); this module does not read captures.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from bctscan._progress import CancelToken, Progress, check_cancel

log = logging.getLogger(__name__)


@dataclass
class SurfaceCheck:
    """What :func:`check_surface` found.

    Attributes
    ----------
    change : MeshDistance or None
        Signed distance (mm, per vertex) to the previous visit's surface after rigid ICP.
    previous_label : str
        The previous surface's name, as given.
    reference : MeshDistance or None
        Signed distance (mm, per vertex; > 0 in front, towards the cameras) to the reference.
    reference_label : str
    accuracy : AccuracyReport or None
        Against the true surface, when one was given.
    contour : ContourError or None
        The side-view contour error (against the true surface, the reference, or the side image).
    contour_against : str
        What the contour error compares with, in words (``"the true surface"``).
    note : str
        Why the contour error is missing, when it is.
    metrics : dict
        JSON-ready numbers: ``change``, ``reference``, ``accuracy``, ``contour`` (each the
        ``as_dict()`` of its record, present when computed).
    summary : str
        The numbers in one or more sentences (starts with a space when not empty).
    """

    change: Any = None
    previous_label: str = ""
    reference: Any = None
    reference_label: str = ""
    accuracy: Any = None
    contour: Any = None
    contour_against: str = ""
    note: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    summary: str = ""


def the(source: str) -> str:
    """A source named with its article: 'true surface' -> 'the true surface'.

    Parameters
    ----------
    source : str

    Returns
    -------
    str
        Unchanged when it already starts with "the " or "a ".
    """
    s = str(source).strip()
    return s if s.lower().startswith(("the ", "a ")) else f"the {s}"


def check_surface(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    previous: tuple[np.ndarray, np.ndarray, str] | None = None,
    reference: tuple[np.ndarray, np.ndarray, str] | None = None,
    truth: Any = None,
    side_image: np.ndarray | str | os.PathLike[str] | None = None,
    side_camera: Any = None,
    contour: bool = True,
    progress: Progress | None = None,
    cancel: CancelToken | None = None,
) -> SurfaceCheck:
    """Compare a reconstructed surface with whatever it can be compared with.

    Parameters
    ----------
    vertices : (V, 3) float ndarray
        mm, left-camera frame.
    faces : (F, 3) int ndarray
    previous : (vertices, faces, label), optional
        An earlier visit's surface: the change since then (rigid ICP first: the patient moves
        between visits).
    reference : (vertices, faces, label), optional
        A reference mesh (another scanner, the mannequin's CAD), in the same frame.
    truth : GroundTruth, optional
        The true surface of a virtual capture: accuracy, and the contour error against it
        (then ``reference`` and the side view are not used for the contour).
    side_image : (M, N) ndarray or path, optional
        The side photograph (or its file, read here: a file that cannot be read gives a note,
        not an error), for the contour error when there is no reference.
    side_camera : SideCamera, optional
        The side camera's model; without it there is no contour error from a reference or
        side image.
    contour : bool
        Also the side-view contour error (default); False when the caller draws its own
        contours (the validation run's plots) and only needs the numbers.
    progress : Progress, optional
        ``"compare"`` before the change, ``"assess"`` before the other steps, ``("assess", 1.0)``
        at the end.
    cancel : CancelToken, optional
        Checked between the steps.

    Returns
    -------
    SurfaceCheck

    Raises
    ------
    Cancelled
        When ``cancel`` is set between two steps.

    Notes
    -----
    A failing contour error never fails the check: its reason goes into ``note``.
    """
    from bctscan.assess._compare import mesh_distance
    from bctscan.assess._contour import contour_error
    from bctscan.assess._register import surface_change

    v, f = np.asarray(vertices), np.asarray(faces)
    out = SurfaceCheck()
    if previous is not None:
        check_cancel(cancel, "comparison")
        if progress:
            progress("compare", 0.0)
        pv, pf, label = previous
        change, _icp = surface_change(v, f, pv, pf)
        out.change, out.previous_label = change, label
        out.metrics["change"] = change.as_dict()
        out.summary += f" Change since {label}: mean {change.mean:.1f} mm, 95% {change.p95:.1f} mm."
    if reference is not None:
        check_cancel(cancel, "comparison")
        if progress:
            progress("assess", 0.0)
        rv, rf, label = reference
        d = mesh_distance(v, f, rv, rf)
        out.reference, out.reference_label = d, label
        out.metrics["reference"] = d.as_dict()
        out.summary += (
            f" Distance to {label}: mean {d.mean:.2f} mm, 95% {d.p95:.2f} mm, max {d.max:.2f} mm."
        )
    if truth is not None:
        check_cancel(cancel, "comparison")
        if progress:
            progress("assess", 0.0)
        from bctscan.assess._accuracy import surface_accuracy
        from bctscan.assess._closest import MeshQuery

        q = MeshQuery(truth.vertices, truth.faces, what="true surface")
        check_cancel(cancel, "comparison")
        acc = surface_accuracy(v, truth, query=q)
        out.accuracy = acc
        out.metrics["accuracy"] = acc.as_dict()
        a = {k: (math.nan if x is None else x) for k, x in out.metrics["accuracy"].items()}
        out.summary += (
            f" Against the true surface: mean {a.get('mean', math.nan):.2f} mm, "
            f"95% {a.get('p95', math.nan):.2f} mm, "
            f"coverage {a.get('coverage', math.nan):.0%}."
        )
        if contour:
            check_cancel(cancel, "comparison")
            try:
                out.contour = contour_error(v, f, truth, reference=truth)
                out.contour_against = "the true surface"
                out.metrics["contour"] = out.contour.as_dict()
            except Exception as exc:  # a contour error is a bonus of the result: never fail it
                log.exception("contour error failed")
                out.note = f"Contour error not available: {exc}"
    elif contour and side_camera is not None and (reference is not None or side_image is not None):
        check_cancel(cancel, "comparison")
        try:
            if reference is not None:
                err = contour_error(v, f, side_camera, reference=(reference[0], reference[1]))
            else:
                if not isinstance(side_image, np.ndarray):
                    from bctscan.io import read_image

                    # not None here: without a reference, this branch needs a side image
                    side_image = read_image(Path(cast("str | os.PathLike[str]", side_image)))
                err = contour_error(v, f, side_camera, side_image=side_image)
            out.contour, out.contour_against = err, the(err.source)
            out.metrics["contour"] = err.as_dict()
        except Exception as exc:  # a contour error is a bonus of the result: never fail it
            log.exception("contour error failed")
            out.note = f"Contour error not available: {exc}"
    elif contour:
        out.note = (
            "The side camera is not calibrated, so no contour error for this scan."
            if side_image is not None
            else "No side view or reference for this scan, so no contour error."
        )
    if progress:
        progress("assess", 1.0)
    return out
