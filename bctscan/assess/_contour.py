"""Side-view contour error: the paper's mannequin validation (Lepoutre et al. 2014, Fig. 10).

The reconstruction and a reference are both seen through the side camera: each gives, on
every image row, the anterior edge of the torso's silhouette (the front profile). The error
on a row is the horizontal offset between the two edges, converted from pixels to mm at the
contour's depth (``Z / fx``, i.e. measured in the plane through the contour point that faces
the side camera) -- the paper's "same plane of projection".

Two kinds of reference:

* a mesh (the virtual rig's truth, or another scanner's mesh in the same frame): its
  silhouette edge is computed exactly from the projected triangle edges, like the
  reconstruction's;
* the side photograph itself: the torso is segmented (Otsu threshold on the smoothed image,
  the largest component, holes filled) and the edge refined to sub-pixel precision where the
  intensity crosses the threshold along the row.

Conventions
-----------
* Meshes are in mm in the left-camera frame; the side camera maps them with
  ``x_side = R x_left + T`` and its intrinsics ``K`` (ideal pinhole; a side image with lens
  distortion ``D`` has its edge points undistorted before comparison).
* Rows are image rows of the side camera (the camera must be roughly upright).
* "Anterior" is the side of the silhouette facing the left camera (the stereo rig looks at
  the front of the torso).
* ``error_mm`` > 0: the reconstruction lies anterior of (outside) the reference.
* ``height_mm``: height of the contour point, up positive, in the side camera frame
  (``-Y_side``), mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bctscan import constants
from bctscan.assess._closest import check_mesh
from bctscan.errors import InputError


@dataclass(frozen=True)
class SideCamera:
    """The side camera: intrinsics ``K`` (3, 3), pose ``x_side = R x_left + T`` (mm), optional
    distortion ``D`` (OpenCV order) of the side photograph."""

    K: np.ndarray
    R: np.ndarray
    T: np.ndarray
    D: np.ndarray | None = None

    @classmethod
    def from_truth(cls, truth) -> SideCamera:
        """From a GroundTruth-like object's ``side_K``, ``side_R``, ``side_T`` (``side_D`` if any)."""
        try:
            K, R, T = truth.side_K, truth.side_R, truth.side_T
        except AttributeError:
            raise InputError("the ground truth has no side camera (side_K, side_R, side_T)") from None
        return cls.make(K, R, T, getattr(truth, "side_D", None))

    @classmethod
    def make(cls, K, R, T, D=None) -> SideCamera:
        K = np.asarray(K, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64).reshape(-1)
        if K.shape != (3, 3) or R.shape != (3, 3) or T.shape != (3,):
            raise InputError(f"side camera needs K (3, 3), R (3, 3), T (3,); got {K.shape}, {R.shape}, {T.shape}")
        if D is not None:
            D = np.asarray(D, dtype=np.float64).reshape(-1)
            if not np.any(D):
                D = None
        return cls(K, R, T, D)

    def to_side(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) left-frame points -> side-camera frame, mm."""
        return points @ self.R.T + self.T

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) left-frame points -> ((N, 2) ideal pixel (u=column, v=row), (N, 3) side frame)."""
        xs = self.to_side(points)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = xs @ self.K.T
            uv = h[:, :2] / h[:, 2:3]
        return uv, xs


@dataclass(frozen=True)
class Profile:
    """Anterior silhouette edge per image row.

    ``rows`` (R,) int; ``u`` (R,) float, column of the edge (px, ideal pinhole); ``points``
    (R, 3) the edge's 3D point in the side frame, mm (NaN for an image profile);
    ``on_boundary`` (R,) bool, for a mesh profile: the edge is (within ``boundary_px`` of)
    the crossing of an open boundary edge of the mesh (an edge used by one triangle), i.e.
    the edge of a hole or of the scan, not the surface's silhouette (None for an image).
    """

    rows: np.ndarray
    u: np.ndarray
    points: np.ndarray
    on_boundary: np.ndarray | None = None


@dataclass(frozen=True)
class ContourError:
    """Contour error along the torso height (see module notes for signs and frames).

    Arrays, one entry per compared side-image row: ``rows``, ``height_mm``, ``error_mm``
    (signed), ``recon_u`` / ``reference_u`` (px), ``mm_per_px``, ``in_roi``, ``valid``,
    ``covered``.
    Two kinds of row are ``valid == False``, plotted but left out of the summaries:

    * rows the scan does not cover (``covered == False``, counted in ``n_uncovered``): the
      reconstruction's front silhouette there is the open edge of a hole (e.g. under the
      breast, where the fold hides the skin from a camera) or of the scan (its top and
      bottom), not the surface -- or, against a reference mesh, the reference's silhouette
      point has no reconstructed surface within ``constants.CONTOUR_GAP_MM`` while the
      reconstruction's own silhouette point lies on the reference surface (the scan is
      right where it is, it just does not reach that far). The per-row distance measures
      missing data there, not inaccuracy (coverage is reported by ``surface_accuracy``);
    * rows where the silhouette runs nearly horizontally (slope above ``max_slope`` px per
      row, e.g. under a ptotic breast): a per-row horizontal distance is meaningless there
      (counted in ``n_excluded``, covered rows only).

    A reconstruction that is wrong where it exists (shifted, bulging) is never uncovered:
    its silhouette is the surface, and its distance from the reference is reported in full.
    Summaries of ``|error_mm|`` over the valid ROI rows (all valid rows when no ROI is
    known): ``max_roi``, ``mean_roi``; over all valid rows: ``max``, ``mean``, ``rms``.
    """

    source: str
    rows: np.ndarray = field(repr=False)
    height_mm: np.ndarray = field(repr=False)
    error_mm: np.ndarray = field(repr=False)
    recon_u: np.ndarray = field(repr=False)
    reference_u: np.ndarray = field(repr=False)
    mm_per_px: np.ndarray = field(repr=False)
    in_roi: np.ndarray = field(repr=False)
    valid: np.ndarray = field(repr=False)
    roi_range_mm: tuple[float, float] | None
    n_rows: int
    n_excluded: int
    max: float
    mean: float
    rms: float
    max_roi: float
    mean_roi: float
    height_at_max_roi: float
    covered: np.ndarray = field(default=None, repr=False)
    n_uncovered: int = 0
    n_uncovered_roi: int = 0

    def __post_init__(self):
        if self.covered is None:
            object.__setattr__(self, "covered", np.ones(len(self.rows), dtype=bool))

    def as_dict(self, arrays: bool = False) -> dict:
        """Summary numbers (and, with ``arrays=True``, the per-row curves as lists)."""
        def f(x):
            return None if x is None or not np.isfinite(x) else float(x)

        d = {
            "source": self.source, "n_rows": self.n_rows, "n_excluded": self.n_excluded,
            "n_uncovered": self.n_uncovered, "n_uncovered_roi": self.n_uncovered_roi,
            "max": f(self.max), "mean": f(self.mean),
            "rms": f(self.rms), "max_roi": f(self.max_roi), "mean_roi": f(self.mean_roi),
            "height_at_max_roi": f(self.height_at_max_roi),
            "roi_range_mm": None if self.roi_range_mm is None else [float(x) for x in self.roi_range_mm],
        }
        if arrays:
            d["height_mm"] = self.height_mm.tolist()
            d["error_mm"] = self.error_mm.tolist()
            d["in_roi"] = self.in_roi.tolist()
            d["valid"] = self.valid.tolist()
            d["covered"] = self.covered.tolist()
        return d

    def format(self) -> str:
        def mm(x):
            return "n/a" if not np.isfinite(x) else f"{x:.3f} mm"

        left_out = []
        if self.n_uncovered:
            left_out.append(f"{self.n_uncovered} not covered by the scan ({self.n_uncovered_roi} in ROI)")
        if self.n_excluded:
            left_out.append(f"{self.n_excluded} with a nearly horizontal silhouette")
        return (f"contour error vs {self.source} over {self.n_rows} rows: "
                f"ROI max {mm(self.max_roi)} mean {mm(self.mean_roi)}; "
                f"all max {mm(self.max)} mean {mm(self.mean)} rms {mm(self.rms)}"
                + (f"; left out: {', '.join(left_out)}" if left_out else ""))


# -- profiles -------------------------------------------------------------------------------


def anterior_sign(camera: SideCamera, vertices: np.ndarray) -> int:
    """+1 when the torso's front (towards the left camera) is at larger image columns, else -1.

    Raises InputError when the side camera does not see the torso side-on and upright.
    """
    c = np.asarray(vertices, dtype=np.float64).mean(axis=0)
    towards = -c / max(np.linalg.norm(c), 1e-9)  # from the torso towards the left camera
    up = np.array([0.0, -1.0, 0.0])
    uv, xs = camera.project(np.stack([c, c + 100.0 * towards, c + 100.0 * up]))
    if xs[0, 2] <= 0:
        raise InputError("the torso is behind the side camera; check side_R / side_T")
    du = uv[1] - uv[0]
    dv = uv[2] - uv[0]
    if not dv[1] < -abs(dv[0]):
        raise InputError("the side camera is not upright (up in the torso is not up in its image)")
    if abs(du[0]) < 0.1 * abs(camera.K[0, 0]) * 100.0 / xs[0, 2]:
        raise InputError("the side camera looks along the stereo rig's axis; it must see the torso side-on")
    return 1 if du[0] > 0 else -1


def boundary_edge_mask(faces: np.ndarray) -> np.ndarray:
    """(3F,) bool over the edges ``faces[:, [0, 1]], [1, 2], [2, 0]`` (in that stacked order):
    True for an open boundary edge (used by exactly one triangle)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    key = e[:, 0] * (int(f.max()) + 1) + e[:, 1]
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    return cnt[inv.reshape(-1)] == 1


def mesh_profile(vertices, faces, camera: SideCamera, sign: int, *, what: str = "mesh",
                 boundary_px: float | None = 1.0) -> Profile:
    """Exact anterior silhouette edge of a mesh in the side camera, per integer image row.

    On each row the edge is the extreme crossing (in the anterior direction ``sign``) of the
    row line with the projected triangle edges. ``on_boundary`` marks the rows where that
    crossing is, or lies within ``boundary_px`` columns of, a crossing of an open boundary
    edge (the rim of a hole or of the scan, which is no silhouette of the surface);
    ``boundary_px=None`` skips that test (``on_boundary`` is None).
    """
    v, f = check_mesh(vertices, faces, what)
    uv, xs = camera.project(v)
    front = xs[:, 2] > 1e-6
    f = f[front[f].all(axis=1)]
    if len(f) == 0:
        raise InputError(f"the {what} is not in front of the side camera")
    rows_all, u_all, p_all, b_all = [], [], [], []
    nf = len(f)
    # open edges, in the same stacked order as below, over all faces
    open_edge = boundary_edge_mask(f) if boundary_px is not None else np.zeros(3 * nf, dtype=bool)
    chunk = 1_000_000
    for s in range(0, nf, chunk):
        fc = f[s : s + chunk]
        e = np.concatenate([fc[:, [0, 1]], fc[:, [1, 2]], fc[:, [2, 0]]])
        m = len(fc)
        ob = np.concatenate([open_edge[s : s + m], open_edge[nf + s : nf + s + m],
                             open_edge[2 * nf + s : 2 * nf + s + m]])
        va, vb = uv[e[:, 0], 1], uv[e[:, 1], 1]
        lo = np.ceil(np.minimum(va, vb)).astype(np.int64)
        hi = np.floor(np.maximum(va, vb)).astype(np.int64)
        # half-open at the top end so a row through a shared vertex is counted once per edge
        hi = np.where(hi == np.maximum(va, vb), hi - 1, hi)
        n = hi - lo + 1
        keep = n > 0
        e, lo, n, ob = e[keep], lo[keep], n[keep], ob[keep]
        if len(e) == 0:
            continue
        idx = np.repeat(np.arange(len(e)), n)
        offs = np.arange(len(idx)) - np.repeat(np.cumsum(n) - n, n)
        r = lo[idx] + offs
        a, b = e[idx, 0], e[idx, 1]
        t = (r - uv[a, 1]) / (uv[b, 1] - uv[a, 1])
        u = uv[a, 0] + t * (uv[b, 0] - uv[a, 0])
        # the 3D point: perspective-correct parameter along the edge
        za, zb = xs[a, 2], xs[b, 2]
        t3 = t * za / ((1.0 - t) * zb + t * za)
        p = xs[a] + t3[:, None] * (xs[b] - xs[a])
        rows_all.append(r)
        u_all.append(u)
        p_all.append(p)
        b_all.append(ob[idx])
    if not rows_all:
        raise InputError(f"the {what} covers no side-camera row")
    r = np.concatenate(rows_all)
    u = np.concatenate(u_all)
    p = np.concatenate(p_all)
    isb = np.concatenate(b_all)
    r0 = r.min()
    ri = r - r0
    su = sign * u
    best = np.full(ri.max() + 1, -np.inf)
    np.maximum.at(best, ri, su)
    best_open = np.full(len(best), -np.inf)
    if isb.any():
        np.maximum.at(best_open, ri[isb], su[isb])
    winner = np.full(len(best), -1, dtype=np.int64)
    hit = np.flatnonzero(su == best[ri])
    winner[ri[hit]] = hit
    ok = winner >= 0
    rows = np.flatnonzero(ok) + r0
    w = winner[ok]
    on_boundary = None if boundary_px is None else best[ok] - best_open[ok] <= boundary_px
    return Profile(rows=rows, u=u[w], points=p[w], on_boundary=on_boundary)


def segment_side_image(image, *, threshold: float | None = None, coarse_sigma: float = 3.0,
                       sigma: float = 1.0) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Segment the torso in a side photograph (coarse, pixel-level mask).

    The image is smoothed enough to wash out projected stripes (``coarse_sigma`` px), then
    split by a three-class Otsu (background | dim skin | lit skin): the torso is everything
    on the far side of the threshold next to the background class, the background being the
    class that fills the image border. The largest connected part, holes filled.

    Returns
    -------
    mask : (H, W) bool
    g : (H, W) float32
        The lightly smoothed (``sigma``) grey image in [0, 1], for sub-pixel refinement.
    threshold : float
    bright : bool
        True when the torso is brighter than the background.
    """
    from scipy import ndimage
    from skimage.filters import threshold_multiotsu

    from bctscan.io import to_float01

    img = np.asarray(image)
    if img.ndim == 3:
        img = to_float01(img).mean(axis=2)
    if img.ndim != 2 or min(img.shape) < 8:
        raise InputError(f"side image must be a 2D (grey) or colour image, got shape {np.asarray(image).shape}")
    f = to_float01(img)
    if float(np.ptp(f)) < 1e-3:
        raise InputError("side image is blank (no contrast); no torso to segment")
    coarse = ndimage.gaussian_filter(f, coarse_sigma)
    g = ndimage.gaussian_filter(f, sigma) if sigma > 0 else f
    if threshold is not None:
        lo = hi = float(threshold)
    else:
        try:
            lo, hi = (float(x) for x in threshold_multiotsu(coarse, classes=3))
        except ValueError:
            raise InputError("side image has too few grey levels to segment the torso") from None
    border = np.concatenate([coarse[0], coarse[-1], coarse[:, 0], coarse[:, -1]])
    bright = bool(np.mean(border > lo) <= 0.5)
    thr = lo if bright else hi
    mask = coarse > thr if bright else coarse < thr
    lab, n = ndimage.label(mask)
    if n == 0:
        raise InputError("no torso found in the side image")
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    mask = ndimage.binary_fill_holes(lab == sizes.argmax())
    return mask, g.astype(np.float32), thr, bright


def image_profile(image, camera: SideCamera, sign: int, *, threshold: float | None = None,
                  sigma: float = 1.0, window: int = 10) -> Profile:
    """Anterior silhouette edge from a side photograph, sub-pixel, per integer image row.

    The coarse edge of :func:`segment_side_image` is refined on each row where the lightly
    smoothed intensity crosses halfway between the local background (outside the edge) and
    the skin just inside the edge -- the skin's own level, so a dark projected stripe
    touching the edge does not pull the edge inwards. Two passes (the second re-reads the
    skin level just inside the first estimate).
    """
    mask, g, _, bright = segment_side_image(image, threshold=threshold, sigma=sigma)
    pol = 1.0 if bright else -1.0
    gp = g * pol  # torso brighter in gp
    h, w = mask.shape
    rows = np.flatnonzero(mask.any(axis=1))
    m = mask[rows]
    if sign > 0:
        c0 = w - 1 - np.argmax(m[:, ::-1], axis=1)  # last torso column
    else:
        c0 = np.argmax(m, axis=1)  # first torso column
    inside = (c0 + sign >= 0) & (c0 + sign < w)  # an edge at the image border is no edge
    rows, c0 = rows[inside], c0[inside]

    def sample(cols):
        cols = np.asarray(cols)
        ci = np.clip(cols, 0, w - 1)
        return np.where((cols >= 0) & (cols < w), gp[rows[:, None] if cols.ndim == 2 else rows, ci], np.nan)

    off_out = np.arange(4, window + 1)
    bg = np.nanmedian(sample(c0[:, None] + sign * off_out[None, :]), axis=1)
    edge = c0.astype(np.float64)
    off_in = np.arange(1, 2 * window + 1)
    for it in range(3):
        ref = np.round(edge).astype(np.int64)
        if it == 0:  # the coarse edge lies outside (smoothing): take the bright skin nearby
            skin = np.nanpercentile(sample(ref[:, None] - sign * off_in[None, :]), 90, axis=1)
        else:  # then the skin's own level just inside the edge found
            skin = np.nanmedian(sample(ref[:, None] - sign * np.array([2, 3])[None, :]), axis=1)
        level = 0.5 * (bg + skin)
        steps = np.arange(window, -window - 1, -1)  # outside -> inside
        cols = ref[:, None] + sign * steps[None, :]
        vals = sample(cols)
        up = vals >= level[:, None]
        first = np.argmax(up, axis=1)  # first column at/above the level, walking inwards
        found = up.any(axis=1) & (first > 0) & (skin - bg > 0.02)
        r = np.arange(len(rows))
        j = np.clip(first, 1, len(steps) - 1)
        v_out, v_in = vals[r, j - 1], vals[r, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip((level - v_out) / (v_in - v_out), 0.0, 1.0)
        new = cols[r, j - 1] - sign * t
        ok = found & np.isfinite(new) & (np.abs(new - c0) <= 2 * window)
        edge = np.where(ok, new, edge)
    u = edge
    v = rows.astype(np.float64)
    if camera.D is not None:
        import cv2

        pts = np.stack([u, v], axis=1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts, camera.K, camera.D, P=camera.K).reshape(-1, 2)
        order = np.argsort(und[:, 1])
        rows_i = np.arange(int(np.ceil(und[order[0], 1])), int(np.floor(und[order[-1], 1])) + 1)
        u = np.interp(rows_i, und[order, 1], und[order, 0])
        rows = rows_i
    return Profile(rows=np.asarray(rows, dtype=np.int64), u=u, points=np.full((len(rows), 3), np.nan))


# -- the comparison -------------------------------------------------------------------------


def roi_height_range(truth_or_vertices, camera: SideCamera, faces=None, face_roi=None) -> tuple[float, float] | None:
    """Height range (mm, ``-Y_side``) of a mesh's ROI faces; None when there is no ROI."""
    if faces is None:
        v = np.asarray(truth_or_vertices.vertices, dtype=np.float64)
        faces = np.asarray(truth_or_vertices.faces)
        face_roi = getattr(truth_or_vertices, "face_roi", None)
    else:
        v = np.asarray(truth_or_vertices, dtype=np.float64)
    if face_roi is None:
        return None
    face_roi = np.asarray(face_roi, dtype=bool)
    if not face_roi.any():
        return None
    idx = np.unique(np.asarray(faces)[face_roi])
    hgt = -camera.to_side(v[idx])[:, 1]
    return float(hgt.min()), float(hgt.max())


def _mesh_parts(obj, what):
    if isinstance(obj, (tuple, list)) and len(obj) in (2, 3):
        return obj[0], obj[1], (obj[2] if len(obj) == 3 else None)
    if hasattr(obj, "vertices") and hasattr(obj, "faces"):
        return obj.vertices, obj.faces, getattr(obj, "face_roi", None)
    raise InputError(f"{what} must be (vertices, faces[, face_roi]) or have .vertices and .faces")


def near_surface(points, vertices, faces, radius: float) -> np.ndarray:
    """(N,) bool: the mesh's surface (not just a vertex) comes within ``radius`` mm of each point.

    Exact: a vertex within ``radius`` decides at once; for the other points only the faces
    with a corner within ``radius`` + the longest edge can come that close, and those are
    searched exactly (point-to-triangle).
    """
    from scipy.spatial import cKDTree

    from bctscan.assess._closest import MeshQuery

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(len(p), dtype=bool)
    fin = np.isfinite(p).all(axis=1)
    if not fin.any():
        return out
    v, f = check_mesh(vertices, faces, "mesh")
    used = np.zeros(len(v), dtype=bool)  # vertices of no face are no surface
    used[f] = True
    if not used.all():
        v, f = v[used], (np.cumsum(used) - 1)[f]
    tree = cKDTree(v)
    d, _ = tree.query(p[fin], distance_upper_bound=radius)
    near = np.isfinite(d)
    idx_fin = np.flatnonzero(fin)
    out[idx_fin[near]] = True
    rest = idx_fin[~near]
    if len(rest) == 0:
        return out
    tri = v[f]
    longest = float(np.sqrt(((tri - np.roll(tri, 1, axis=1)) ** 2).sum(axis=2).max()))
    hits = tree.query_ball_point(p[rest], radius + longest)
    cand = np.zeros(len(v), dtype=bool)
    for h in hits:
        cand[h] = True
    sub = f[cand[f].any(axis=1)]
    if len(sub) == 0:
        return out
    dist = MeshQuery(v, sub).closest(p[rest], exact=True).distance
    out[rest] = dist <= radius
    return out


def contour_error(
    vertices,
    faces,
    camera,
    *,
    reference=None,
    side_image=None,
    roi=None,
    threshold: float | None = None,
    max_slope: float = 3.0,
    boundary_px: float = 1.0,
    gap_mm: float | None = None,
    coverage_reference=None,
) -> ContourError:
    """Side-view contour error of a reconstruction against a reference mesh or a side photo.

    Parameters
    ----------
    vertices : (V, 3) float, mm, left-camera frame
    faces : (F, 3) int
        The reconstructed mesh.
    camera : SideCamera or GroundTruth-like
        The side camera (a truth object's ``side_K/side_R/side_T`` are used).
    reference : (vertices, faces[, face_roi]) or mesh-like, optional
        Reference mesh in the same frame (e.g. the truth, or another scanner's mesh
        aligned with :func:`align_icp`). Its ``face_roi`` (if any) gives the ROI heights.
    side_image : (H, W) or (H, W, 3) array, optional
        The side photograph; exactly one of ``reference`` and ``side_image`` is needed.
    roi : (lo, hi) heights in mm, or GroundTruth-like, optional
        ROI height range (``-Y_side``); by default from the reference's ``face_roi``; without
        any, every row counts as ROI.
    threshold : float, optional
        Segmentation threshold in [0, 1] for ``side_image`` (default: three-class Otsu).
    max_slope : float
        Rows where the reference's or the reconstruction's silhouette moves more than this
        many columns per row (nearly horizontal, within ~18 degrees for 3, or jumping from
        one surface to another) are excluded from the summaries.
    boundary_px : float
        A row whose reconstructed silhouette is within this many columns of the crossing of
        an open boundary edge of the reconstruction (a hole's or the scan's rim) is not
        covered by the scan (see :class:`ContourError`).
    gap_mm : float
        Against a reference mesh, a row is also not covered when the reference's silhouette
        point has no reconstructed surface within ``gap_mm`` while the reconstruction's own
        silhouette point lies within ``gap_mm`` of the reference (default
        ``constants.CONTOUR_GAP_MM``, 1 mm: the scan's silhouette is on the true surface, the
        true silhouette is not on the scan -- missing data, not a shifted surface; a surface
        shifted by more than ``gap_mm`` fails the second test and is reported in full).
    coverage_reference : (vertices, faces[, face_roi]) or mesh-like, optional
        With ``side_image``: a mesh of the true surface (e.g. the virtual rig's truth) used
        only for that coverage test (a photograph has no 3D silhouette point). Without it,
        a side-image comparison detects uncovered rows from the open boundary alone.

    Returns
    -------
    ContourError
    """
    cam = camera if isinstance(camera, SideCamera) else SideCamera.from_truth(camera)
    v, f = check_mesh(vertices, faces, "reconstruction")
    if (reference is None) == (side_image is None):
        raise InputError("contour_error needs exactly one reference: a mesh (reference=) or a side image (side_image=)")
    sign = anterior_sign(cam, v)
    rec = mesh_profile(v, f, cam, sign, what="reconstruction", boundary_px=boundary_px)
    gap = constants.CONTOUR_GAP_MM if gap_mm is None else float(gap_mm)
    roi_range = None
    if roi is not None:
        if isinstance(roi, tuple | list) and len(roi) == 2 and np.isscalar(roi[0]):
            roi_range = (float(min(roi)), float(max(roi)))
        else:
            roi_range = roi_height_range(roi, cam)
    if reference is not None:
        rv, rf, rroi = _mesh_parts(reference, "reference")
        rv, rf = check_mesh(rv, rf, "reference mesh")
        ref = mesh_profile(rv, rf, cam, sign, what="reference mesh", boundary_px=None)
        if roi_range is None and rroi is not None:
            roi_range = roi_height_range(rv, cam, rf, rroi)
        source = "reference mesh"
    else:
        ref = image_profile(side_image, cam, sign, threshold=threshold)
        source = "side image"
    common, ia, ib = np.intersect1d(rec.rows, ref.rows, return_indices=True)
    if len(common) == 0:
        raise InputError(f"the reconstruction and the {source} share no side-camera rows; wrong side camera?")
    # rows the scan does not cover: the reconstruction's silhouette is the rim of a hole or of
    # the scan (an open boundary edge), or -- against a mesh -- the reference's silhouette
    # point has no reconstructed surface near it while the reconstruction's silhouette point
    # lies on the reference (missing data, not a shifted surface)
    covered = ~rec.on_boundary[ia]
    if reference is not None:
        cov, cv, cf = ref, rv, rf
    elif coverage_reference is not None:
        cv, cf, _ = _mesh_parts(coverage_reference, "coverage_reference")
        cv, cf = check_mesh(cv, cf, "coverage reference mesh")
        cov = mesh_profile(cv, cf, cam, sign, what="coverage reference mesh", boundary_px=None)
    else:
        cov = None
    if cov is not None and covered.any():
        pos = np.searchsorted(cov.rows, common)
        pos = np.minimum(pos, len(cov.rows) - 1)
        has = cov.rows[pos] == common
        chk = np.flatnonzero(covered & has)
        cov_left = (cov.points[pos[chk]] - cam.T) @ cam.R  # side frame -> left frame
        reached = near_surface(cov_left, v, f, gap)
        miss = chk[~reached]
        if len(miss):
            rec_left = (rec.points[ia[miss]] - cam.T) @ cam.R
            on_ref = near_surface(rec_left, cv, cf, gap)
            covered[miss[on_ref]] = False
    # rows where the silhouette runs nearly horizontally (under the breast) are ill-posed for a
    # per-row horizontal comparison: a tiny vertical offset becomes a huge error there
    # (either silhouette: where the scan's jumps from one surface to another, e.g. from the
    # lowest reconstructed row of the breast to the chest wall, the row compares two parts)
    if len(common) > 1:
        slope = np.maximum(np.abs(np.gradient(ref.u[ib], common)), np.abs(np.gradient(rec.u[ia], common)))
    else:
        slope = np.zeros(1)
    steep = slope > max_slope
    depth_pts = ref.points[ib] if reference is not None else rec.points[ia]
    mm_per_px = depth_pts[:, 2] / cam.K[0, 0]
    height = -depth_pts[:, 1]
    err = sign * (rec.u[ia] - ref.u[ib]) * mm_per_px
    order = np.argsort(height)
    common, height, err, mm_per_px = common[order], height[order], err[order], mm_per_px[order]
    rec_u, ref_u = rec.u[ia][order], ref.u[ib][order]
    covered = covered[order]
    steep = steep[order]
    valid = ~steep & covered
    in_roi = np.ones(len(common), dtype=bool) if roi_range is None else (
        (height >= roi_range[0]) & (height <= roi_range[1]))
    a = np.abs(err)
    use = valid & in_roi
    ar = a[use]
    if len(ar):
        j = int(np.argmax(ar))
        max_roi, mean_roi, h_max = float(ar[j]), float(ar.mean()), float(height[use][j])
    else:
        max_roi = mean_roi = h_max = float("nan")
    av = a[valid] if valid.any() else np.array([np.nan])
    return ContourError(
        source=source, rows=common, height_mm=height, error_mm=err, recon_u=rec_u,
        reference_u=ref_u, mm_per_px=mm_per_px, in_roi=in_roi, valid=valid, roi_range_mm=roi_range,
        n_rows=len(common), n_excluded=int((steep & covered).sum()), max=float(np.max(av)),
        mean=float(np.mean(av)), rms=float(np.sqrt(np.mean(av ** 2))), max_roi=max_roi, mean_roi=mean_roi,
        height_at_max_roi=h_max, covered=covered, n_uncovered=int((~covered).sum()),
        n_uncovered_roi=int((~covered & in_roi).sum()),
    )
