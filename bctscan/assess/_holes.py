"""Holes of a scanned surface: boundary loops, and the small holes a dark areola leaves.

A scan often loses the dark areola around a nipple: the mesh has a small hole there. Its
centre is where the nipple is, but the centre of the rim lies inside the breast's dome (the
rim is a ring on a curved surface), a few mm behind the skin. :func:`small_holes` puts each
hole's centre back on the skin: a quadratic height field is fitted to the surface around the
hole, in the plane of its rim, and evaluated at the rim's centre. (The nipple's own height
above the areola is not in the scan and is not added.)
"""

from __future__ import annotations

import numpy as np

from bctscan.assess._silhouette import boundary_edge_mask


def boundary_loops(faces: np.ndarray) -> list[list[int]]:
    """The boundary of a triangle set as loops of vertex indices: the outline and every hole.

    Each loop follows its faces' boundary edges (``a -> b`` as in the face).

    Parameters
    ----------
    faces : (F, 3) int ndarray
        The triangles.

    Returns
    -------
    list of list of int
        One list of vertex indices per loop (loops under 3 vertices left out).
    """
    faces = np.asarray(faces)
    if not len(faces):
        return []
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    bnd = e[boundary_edge_mask(faces)]
    nxt: dict[int, list[int]] = {}
    for a, b in bnd:
        nxt.setdefault(int(a), []).append(int(b))
    loops = []
    for a0 in list(nxt):
        while nxt.get(a0):
            loop = [a0]
            a = a0
            while True:
                lst = nxt.get(a)
                if not lst:
                    break
                b = lst.pop()
                if b == a0:
                    break
                loop.append(b)
                a = b
                if len(loop) > len(bnd):
                    break
            if len(loop) >= 3:
                loops.append(loop)
    return loops


def small_holes(
    vertices: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    *,
    perimeter_mm: tuple[float, float] = (40.0, 160.0),
    ring_mm: float = 12.0,
) -> np.ndarray:
    """The small holes of a mesh, each with its centre on the surface the hole interrupts.

    Only round holes are kept (the rim's second in-plane extent at least half its first): a
    lost areola is round, a gap along a stripe is long.

    Parameters
    ----------
    vertices : (V, 3) float, mm
        The mesh's vertices.
    faces : (F, 3) int
        Its triangles.
    normals : (V, 3) float
        Unit vertex normals (outwards).
    perimeter_mm : (float, float)
        Holes with a perimeter in this range (mm) are kept: an areola (13 to 50 mm across),
        not the outline, not a gap of a stripe or two.
    ring_mm : float
        Width of the band of surface around the rim that the height field is fitted to, mm.

    Returns
    -------
    (H, 4) float
        Per hole: the centre (mm, the mesh's frame), on the fitted surface when the band
        around the rim has enough vertices (else the rim's centroid), and the perimeter (mm).
    """
    from scipy.spatial import cKDTree

    out = []
    tree: cKDTree | None = None
    for loop in boundary_loops(faces):
        rim = vertices[loop]
        per = float(np.linalg.norm(np.roll(rim, -1, axis=0) - rim, axis=1).sum())
        if not perimeter_mm[0] < per < perimeter_mm[1]:
            continue
        centre = rim.mean(axis=0)
        # the rim's plane, its normal turned outwards like the surface around it
        _, sv, vt = np.linalg.svd(rim - centre)
        if sv[1] < 0.5 * sv[0]:
            continue
        nrm = vt[2] if vt[2] @ normals[loop].sum(axis=0) > 0 else -vt[2]
        if tree is None:
            tree = cKDTree(vertices)
        r_rim = float(np.linalg.norm(rim - centre, axis=1).max())
        near = np.asarray(tree.query_ball_point(centre, r_rim + ring_mm), dtype=int)
        band = vertices[near] - centre
        band = band[np.linalg.norm(band - np.outer(band @ nrm, nrm), axis=1) > 0.5 * r_rim]
        band = band[band @ nrm > -r_rim]  # the front of the dome, not a fold behind it
        if len(band) >= 12:
            u, w = vt[0], vt[1]
            a, b, h = band @ u, band @ w, band @ nrm
            design = np.column_stack([np.ones_like(a), a, b, a * a, a * b, b * b])
            coef, *_ = np.linalg.lstsq(design, h, rcond=None)
            centre = centre + float(coef[0]) * nrm
        out.append([*centre, per])
    return np.array(out).reshape(-1, 4)
