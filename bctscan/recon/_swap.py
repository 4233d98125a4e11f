"""Is the pair swapped? Two views of the same stripe ends, as given and exchanged.

A swapped pair (left camera's picture given as the right one) rectifies with the wrong
maps. Stripe ends that disagree in row after rectification suggest a swap -- but ends at an
occluding contour (a deep fold, a turned torso) disagree legitimately on some rigs, so the
verdict is relative: exchanged, the pair must agree clearly better row by row.
"""

from __future__ import annotations

import cv2
import numpy as np

from bctscan.recon._edges import EdgeSet
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._rectify import Rectification, rectify


def looks_swapped(
    edges: tuple[EdgeSet, EdgeSet],
    inside: tuple[np.ndarray, np.ndarray],
    area: tuple[np.ndarray, np.ndarray],
    area_camera: tuple[np.ndarray, np.ndarray],
    rect: Rectification,
    p: ReconstructionParams,
) -> tuple[bool, float]:
    """Whether the pair looks swapped, and by how many rows the stripes' ends disagree.

    Parameters
    ----------
    edges : (EdgeSet, EdgeSet)
        Left and right labelled edges (rectified).
    inside : ((H, W) bool ndarray, (H, W) bool ndarray)
        Where each rectified image has picture (not the warp's empty border).
    area : ((H, W) bool ndarray, (H, W) bool ndarray)
        The rectified stripe areas.
    area_camera : ((h, w) bool ndarray, (h, w) bool ndarray)
        The stripe areas in the camera pictures (before rectification).
    rect : Rectification
    p : ReconstructionParams
        ``swap_end_rows`` (share of the image height), ``swap_min_agreement``,
        ``swap_agreement_margin``.

    Returns
    -------
    swapped : bool
    misalignment_rows : float
        Median row difference of the same stripe edge's ends in both images.
    """
    misalign = end_row_misalignment(edges, inside)
    h = inside[0].shape[0]
    if misalign <= p.swap_end_rows * h:
        return False, misalign
    return swapped_aligns_better(area, area_camera, rect, p), misalign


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


def swapped_aligns_better(
    area: tuple[np.ndarray, np.ndarray],
    area_camera: tuple[np.ndarray, np.ndarray],
    rect: Rectification,
    p: ReconstructionParams,
) -> bool:
    """Whether the pair rectified the other way round agrees better row by row (a swap).

    Parameters
    ----------
    area : (ndarray, ndarray)
        The left and right stripe areas, rectified as given.
    area_camera : (ndarray, ndarray)
        The same in the camera pictures (before rectification); None where unknown.
    rect : Rectification
        The pair's rectification.
    p : ReconstructionParams
        ``swap_min_agreement``, ``swap_agreement_margin``.

    Returns
    -------
    bool
        True when exchanged the pictures agree well and clearly better than as given (or
        when a camera-frame area is missing).
    """
    sl, sr = area_camera
    if sl is None or sr is None:
        return True
    as_given = _row_profile_agreement(area[0], area[1])
    swapped = _row_profile_agreement(
        rectify(sr.astype(np.uint8), rect, "left", interpolation=cv2.INTER_NEAREST) > 0,
        rectify(sl.astype(np.uint8), rect, "right", interpolation=cv2.INTER_NEAREST) > 0,
    )
    # exchanged, the pair must agree well in its own right (views 60 degrees apart agree
    # poorly either way round: no evidence of a swap) and clearly better than as given
    return swapped > p.swap_min_agreement and swapped > as_given + p.swap_agreement_margin


def end_row_misalignment(
    edges: tuple[EdgeSet, EdgeSet], inside: tuple[np.ndarray, np.ndarray]
) -> float:
    """Median row difference of the top and bottom ends of the same stripe edge in both images.

    After a correct rectification a stripe that ends at a physical boundary (the torso's
    outline, a shadow, the slide's edge) ends on the same row in both images; with the images
    swapped each is warped by the other camera's rectification and the ends drift apart
    (keystone). Ends touching the border of the rectified image are ignored.

    Parameters
    ----------
    edges : (EdgeSet, EdgeSet)
        The left and right image's edges.
    inside : (ndarray, ndarray)
        Each rectified image's valid area (ends at its border are ignored).

    Returns
    -------
    float
        Median row difference, rows (0 when too few stripe ends are seen in both).
    """
    ends = []
    for e, ins in zip(edges, inside):
        order = np.lexsort((e.row, e.edge_id))
        ids, rows, xs = e.edge_id[order], e.row[order], e.x[order]
        u, first = np.unique(ids, return_index=True)
        last = np.r_[first[1:] - 1, ids.size - 1]
        h, w = ins.shape
        out = {}
        for k, (a, b) in zip(u.tolist(), zip(first.tolist(), last.tolist())):
            ra, rb = int(rows[a]), int(rows[b])
            ca, cb = int(np.clip(round(xs[a]), 0, w - 1)), int(np.clip(round(xs[b]), 0, w - 1))
            top_ok = ra >= 3 and ins[ra - 3, ca]
            bot_ok = rb <= h - 4 and ins[rb + 3, cb]
            out[k] = (ra if top_ok else None, rb if bot_ok else None)
        ends.append(out)
    diffs = []
    for k in set(ends[0]) & set(ends[1]):
        for j in (0, 1):
            a, b = ends[0][k][j], ends[1][k][j]
            if a is not None and b is not None:
                diffs.append(abs(a - b))
    return float(np.median(diffs)) if len(diffs) >= 10 else 0.0
