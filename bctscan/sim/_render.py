"""The renderer: ray-cast the mannequin, light it and turn the light into a DSLR's file.

The mannequin is ray-cast with trimesh + embreex, lit by the stripe projector and the room,
and the light turned into a DSLR's file (JPEG, or 16-bit PNG / 12-bit TIFF).

Per pixel, one ray through the pixel centre (exact undistortion) finds the surface (embree,
then the exact float64 intersection with the hit triangle). The projector light is analytic:
the point is projected into the projector, the continuous slide column is run through the
slide convolved with the projector's defocus and the pixel's footprint on the slide
(:mod:`bctscan.sim._stripes`), a shadow ray towards the projector tells whether it is lit.
Then Lambertian shading with the beam's hot spot and inverse-square fall-off, diffuse room
light, the skin's albedo, vignetting, lens blur, shot and read noise, white balance, the tone
curve and the file; each camera of the pair may differ (:class:`~bctscan.sim.SensorOverride`).
The sensor model is in :mod:`bctscan.sim._sensor`, the ground truth in
:mod:`bctscan.sim._ground_truth`.

This module is longer than the house's 500 lines on purpose: :class:`World` is one object
whose ray casting, projector light and shading share the mesh, its BVH and the per-view hit
caches, and a render reads top to bottom here.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import trimesh

from bctscan.errors import MissingExtraError

try:
    from trimesh.ray.ray_pyembree import RayMeshIntersector
except ImportError:  # embreex comes with the [sim] extra
    raise MissingExtraError("sim", "the virtual rig (ray-traced scenes)") from None

from bctscan.rig._pattern import render_slide
from bctscan.sim._camera import PinholeCamera, RigGeometryTruth, build_rig
from bctscan.sim._config import SceneConfig, scaled_profile
from bctscan.sim._mannequin import Mannequin, make_mannequin
from bctscan.sim._sensor import dslr_image
from bctscan.sim._skin import SkinModel
from bctscan.sim._stripes import slide_value, white_intervals

#: Rays per embree call (bounds memory).
CHUNK = 1 << 19
#: Offset of shadow-ray origins off the surface, mm.
SHADOW_EPS_MM = 0.03

_ROLE_IDS = {"left": 1, "right": 2, "side": 3}
#: The (shutter s, ISO) at which a virtual camera sees the scene's own exposure.
VIRTUAL_EXPOSURE = (1.0 / 60.0, 200.0)


@dataclass(frozen=True)
class ScaledPattern:
    """The stripe slide shown with its white at ``alpha`` of full (0 < alpha <= 1)."""

    alpha: float


@dataclass
class ViewHits:
    """What one camera's pixel rays hit.

    Attributes
    ----------
    tri : (H*W,) int64, hit triangle per pixel (-1: none)
    P : (N, 3) float64, world hit points of the pixels with ``tri >= 0``, mm
    index : (N,) int64, flat pixel index of each hit
    N : (N, 3) float64, interpolated unit normals
    Ng : (N, 3) float64, geometric (face) unit normals
    lit : (N,) bool, lit by the projector (facing it, inside the slide, not shadowed)
    bary : (N, 3) float64, barycentric weights of the hit triangle's vertices
    """

    tri: np.ndarray
    P: np.ndarray
    index: np.ndarray
    N: np.ndarray
    Ng: np.ndarray
    bary: np.ndarray
    lit: np.ndarray | None = None


class World:
    """The virtual rig's world: devices, the subject mesh in the rig frame, skin, light.

    Parameters
    ----------
    config : SceneConfig
    seed : int
    scale : float
        Image size and focal length (px) factor; the geometry is unchanged.
    """

    def __init__(self, config: SceneConfig, seed: int = 0, scale: float = 1.0) -> None:
        self.config = config
        self.seed = int(seed)
        self.profile = scaled_profile(config.rig, scale)
        g = self.profile.geometry
        self.mannequin: Mannequin | None = None
        self.skin: SkinModel | None = None
        if config.target == "mannequin":
            m = make_mannequin(config.mannequin)
            self.mannequin = m
            yaw = np.radians(config.pose_yaw_deg)
            Ry = np.array(
                [[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]]
            )
            self.R_mw = np.diag([1.0, -1.0, -1.0]) @ Ry
            self.t_mw = np.array(
                [0.0, config.aim_height_mm, g.standoff_mm + config.mannequin.chest_depth_mm + 20.0]
            )
            self.t_mw = self.t_mw + np.asarray(config.pose_offset_mm, dtype=np.float64)
            verts = m.vertices @ self.R_mw.T + self.t_mw
            faces = m.faces
            self.face_roi = m.face_roi
            self.face_part = m.face_part
            self.skin = SkinModel(config.skin, m, self.seed)
            centre = self.t_mw.copy()
            centre[1] = self.t_mw[1] - config.mannequin.nipple_height_mm
        else:
            self.R_mw = np.eye(3)
            self.t_mw = np.zeros(3)
            rig0 = build_rig(self.profile)
            L = rig0.left
            pp = config.plane
            hs = pp.half_size_mm
            corners = np.array(
                [
                    [-hs, -hs, pp.depth_mm],
                    [hs, -hs, pp.depth_mm],
                    [hs, hs, pp.depth_mm],
                    [-hs, hs, pp.depth_mm],
                ]
            )
            verts = corners @ L.R + L.C  # left camera frame -> world
            faces = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.int32)
            self.face_roi = np.ones(2, dtype=bool)
            self.face_part = np.zeros(2, dtype=np.int8)
            centre = L.C + L.R[2] * pp.depth_mm
        self.rig: RigGeometryTruth = build_rig(self.profile, subject_centre=centre)
        self.subject_centre = centre
        self.mesh = trimesh.Trimesh(verts, faces, process=False)
        self.V = np.asarray(self.mesh.vertices, dtype=np.float64)
        self.F = np.asarray(self.mesh.faces, dtype=np.int64)
        self.face_normals = np.asarray(self.mesh.face_normals, dtype=np.float64)
        self.vertex_normals = np.asarray(self.mesh.vertex_normals, dtype=np.float64)
        self._ray = RayMeshIntersector(self.mesh)
        self.intervals = white_intervals(self.profile.pattern)
        self._slide = render_slide(self.profile.pattern)
        self._hits: dict[str, ViewHits] = {}
        self._rays: dict = {}
        self._ray._scene  # noqa: B018 -- builds the BVH now, not racing in two capture threads
        if self.skin is not None:  # smooth albedo per vertex; faces near marks get per-point detail
            Vm = (self.V - self.t_mw) @ self.R_mw
            self._vertex_albedo = self.skin.base_albedo(Vm).astype(np.float32)
            self._face_marked = np.asarray(self.skin.marked_vertices(Vm)[self.F].any(axis=1))
        self.rays_cast = 0
        #: Exposure set on each camera (``"left"``, ``"right"``, ``"side"``) relative to the
        #: scene's, stops: shutter time and ISO as one linear gain on the light before the
        #: noise, saturation and tone curve (:meth:`sensor`). Empty: the scene's exposure.
        self.camera_stops: dict[str, float] = {}
        self._camera_settings: dict[str, tuple[float, float]] = {}
        light = config.light
        if light.backdrop_gap_mm is not None:  # measured from the subject's rearmost point
            self.backdrop_distance_mm = float(
                self.V[:, 2].max() - centre[2] + light.backdrop_gap_mm
            )
        else:
            self.backdrop_distance_mm = float(light.backdrop_distance_mm)

    # ---------------------------------------------------------------- exposure ------------
    def exposure(self, role: str) -> tuple[float, float]:
        """The ``(shutter_s, iso)`` camera ``role`` is set to.

        That is :data:`VIRTUAL_EXPOSURE` unless :meth:`set_exposure` changed it.

        Parameters
        ----------
        role : str
            ``"left"``, ``"right"`` or ``"side"``.

        Returns
        -------
        shutter_s : float
            Shutter time, s.
        iso : float
        """
        return self._camera_settings.get(role, VIRTUAL_EXPOSURE)

    def set_exposure(self, role: str, shutter_s: float, iso: float) -> tuple[float, float]:
        """Set camera ``role``'s shutter time (s) and ISO.

        The scene's exposure is that of :data:`VIRTUAL_EXPOSURE`, so twice the shutter time
        is one stop more light.

        Parameters
        ----------
        role : str
            ``"left"``, ``"right"`` or ``"side"``.
        shutter_s : float
            Shutter time, s (> 0).
        iso : float
            ISO sensitivity (> 0).

        Returns
        -------
        shutter_s : float
            The shutter time accepted, s (all positive values are).
        iso : float
            The ISO accepted.

        Raises
        ------
        ValueError
            If either value is not positive.
        """
        if not (shutter_s > 0 and iso > 0):
            raise ValueError(f"shutter {shutter_s!r} s and ISO {iso!r} must be positive")
        t0, iso0 = VIRTUAL_EXPOSURE
        self._camera_settings[role] = (float(shutter_s), float(iso))
        self.camera_stops[role] = float(np.log2(shutter_s / t0) + np.log2(iso / iso0))
        return self._camera_settings[role]

    # ---------------------------------------------------------------- ray casting ---------
    def first_hits(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Index of the first triangle each ray hits (-1 if none), chunked through embree.

        Parameters
        ----------
        origins : (N, 3) or (1, 3) float64
            Ray origins, mm, rig frame (one row is shared by all rays).
        dirs : (N, 3) float64
            Unit ray directions.

        Returns
        -------
        (N,) int64
            Triangle index per ray, -1 for a miss.
        """
        n = len(dirs)
        out = np.empty(n, dtype=np.int64)
        o = np.broadcast_to(origins, dirs.shape)
        scene = self._ray._scene  # trimesh's scaled embree scene; our directions are unit already
        for a in range(0, n, CHUNK):
            out[a : a + CHUNK] = scene.run(o[a : a + CHUNK], dirs[a : a + CHUNK])
        self.rays_cast += n
        return out

    def occluded(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Whether each ray hits the mesh at all (a shadow ray).

        Parameters
        ----------
        origins : (N, 3) float64
            Ray origins, mm, rig frame.
        dirs : (N, 3) float64
            Unit ray directions.

        Returns
        -------
        (N,) bool
        """
        return self.first_hits(origins, dirs) >= 0

    def exact_intersection(self, o: np.ndarray, d: np.ndarray, tri: np.ndarray):
        """Float64 ray/triangle intersection (Moller-Trumbore) with known triangles.

        Parameters
        ----------
        o : (N, 3) float64
            Ray origins, mm, rig frame.
        d : (N, 3) float64
            Unit ray directions.
        tri : (N,) int
            The triangle each ray hits.

        Returns
        -------
        t : (N,) float64
            Distance along the ray, mm.
        bary : (N, 2) float64
            Barycentric ``(u, v)`` of the hit, clipped into the triangle.
        """
        f = self.F[tri]
        v0, v1, v2 = self.V[f[:, 0]], self.V[f[:, 1]], self.V[f[:, 2]]
        e1, e2 = v1 - v0, v2 - v0
        pvec = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pvec)
        inv = 1.0 / det
        tvec = o - v0
        u = np.einsum("ij,ij->i", tvec, pvec) * inv
        qvec = np.cross(tvec, e1)
        v = np.einsum("ij,ij->i", d, qvec) * inv
        t = np.einsum("ij,ij->i", e2, qvec) * inv
        u = np.clip(u, 0.0, 1.0)
        v = np.clip(v, 0.0, 1.0)
        over = u + v > 1.0
        s = u + v
        u = np.where(over, u / s, u)
        v = np.where(over, v / s, v)
        return t, np.stack([u, v], axis=1)

    def rays(self, cam: PinholeCamera) -> np.ndarray:
        """Unit world directions of every pixel centre of ``cam`` (cached).

        Parameters
        ----------
        cam : PinholeCamera

        Returns
        -------
        (H*W, 3) float64
        """
        key = (cam.name, cam.width, cam.height)
        if key not in self._rays:
            self._rays[key] = cam.grid_rays().reshape(-1, 3)
        return self._rays[key]

    def trace(self, cam: PinholeCamera) -> ViewHits:
        """Cast every pixel-centre ray of ``cam``; cached per camera name.

        Parameters
        ----------
        cam : PinholeCamera

        Returns
        -------
        ViewHits
            The camera's first hits on the mesh.
        """
        if cam.name in self._hits:
            return self._hits[cam.name]
        hits = self.intersect(cam.C, self.rays(cam))
        self._hits[cam.name] = hits
        return hits

    def intersect(self, C: np.ndarray, dirs: np.ndarray) -> ViewHits:
        """First hits of rays from one centre ``C`` along unit ``dirs``.

        Parameters
        ----------
        C : (3,) float64
            Common ray origin, mm, rig frame.
        dirs : (N, 3) float64
            Unit ray directions.

        Returns
        -------
        ViewHits
            Triangles, points (mm), shading and geometric normals of the hits.
        """
        tri = self.first_hits(C[None, :], dirs)
        index = np.flatnonzero(tri >= 0)
        d = dirs[index]
        o = np.broadcast_to(C, d.shape)
        t, bc = self.exact_intersection(o, d, tri[index])
        P = C + d * t[:, None]
        f = self.F[tri[index]]
        w0 = 1.0 - bc[:, 0] - bc[:, 1]
        N = (
            self.vertex_normals[f[:, 0]] * w0[:, None]
            + self.vertex_normals[f[:, 1]] * bc[:, 0:1]
            + self.vertex_normals[f[:, 2]] * bc[:, 1:2]
        )
        N /= np.linalg.norm(N, axis=1, keepdims=True)
        Ng = self.face_normals[tri[index]]
        # normals face the camera for shading purposes
        return ViewHits(tri, P, index, N, Ng, bary=np.column_stack([w0, bc]))

    # ---------------------------------------------------------------- light ---------------
    def projector_light(self, P, N, Ng, slide_mode, extra_sigma, footprint, proj=None):
        """Irradiance from the projector at points P (N, 3) and whether each is lit.

        ``N``/``Ng`` may be a single (3,) normal shared by all points (the backdrop). Works
        in cache-sized chunks.

        Parameters
        ----------
        P : (N, 3) float64
            Points, mm, rig frame.
        N : (N, 3) or (3,) float64
            Shading normals.
        Ng : (N, 3) or (3,) float64
            Geometric normals (for the shadow test and back-facing).
        slide_mode : str, ndarray or ScaledPattern
            ``"pattern"``, ``"white"``, ``"off"``/``"black"``, a slide image, or the stripe
            slide at a lower white level.
        extra_sigma : (N,) float64
            Blur added to the projector's defocus, slide px.
        footprint : (N,) float64
            Each point's pixel footprint along the slide columns, slide px.
        proj : tuple of three (N,) float64, optional
            ``self.rig.projector.project(P)`` when already computed.

        Returns
        -------
        E : (N,) float64
            Irradiance, relative (0 where unlit).
        lit : (N,) bool
            Inside the beam, facing it and not in shadow.
        s : (N,) float64
            Slide column, slide px.
        """
        n = len(P)
        step = 1 << 17
        if n <= step:
            return self._projector_light(P, N, Ng, slide_mode, extra_sigma, footprint, proj)
        E = np.empty(n)
        lit = np.empty(n, dtype=bool)
        s_out = np.empty(n)
        if proj is None:
            proj = self.rig.projector.project(P)
        for a in range(0, n, step):
            sl = slice(a, a + step)
            nn = N if N.ndim == 1 else N[sl]
            ng = Ng if Ng.ndim == 1 else Ng[sl]
            E[sl], lit[sl], s_out[sl] = self._projector_light(
                P[sl],
                nn,
                ng,
                slide_mode,
                extra_sigma[sl],
                footprint[sl],
                tuple(q[sl] for q in proj),
            )
        return E, lit, s_out

    def _projector_light(self, P, N, Ng, slide_mode, extra_sigma, footprint, proj=None):
        pr = self.rig.projector
        spec = pr.spec
        s, r, zp = pr.project(P) if proj is None else proj
        Lv = pr.C - P
        dist = np.sqrt(np.einsum("ij,ij->i", Lv, Lv))
        lvec = Lv / dist[:, None]
        if N.ndim == 1:
            cos = lvec @ N
            cosg = cos
        else:
            cos = np.einsum("ij,ij->i", N, lvec)
            cosg = np.einsum("ij,ij->i", Ng, lvec)
        inside = (zp > 0) & (s >= 0) & (s < spec.width) & (r >= 0) & (r < spec.height)
        cand = inside & (cosg > 0) & (cos > 0)
        lit = cand.copy()
        ci = np.flatnonzero(cand)
        if len(ci):
            ng = Ng if Ng.ndim == 1 else Ng[ci]
            o = P[ci] + ng * SHADOW_EPS_MM + lvec[ci] * SHADOW_EPS_MM
            lit[ci] = ~self.occluded(o, lvec[ci])
        li = np.flatnonzero(lit)
        val = np.zeros(len(P))
        if isinstance(slide_mode, np.ndarray):  # any other slide, sampled (before the string tests)
            sl = slide_mode if slide_mode.ndim == 2 else slide_mode.mean(axis=2)
            sl = sl.astype(np.float32) / 255.0
            if spec.defocus_px > 0:
                sl = cv2.GaussianBlur(sl, (0, 0), spec.defocus_px)
            sx = (s[li] - 0.5) * sl.shape[1] / spec.width
            sy = (r[li] - 0.5) * sl.shape[0] / spec.height
            val[li] = _sample_bilinear(sl, sx, sy)
        elif isinstance(slide_mode, ScaledPattern):  # the stripe slide at a lower white level
            sig = np.sqrt(spec.defocus_px**2 + extra_sigma[li] ** 2)
            val[li] = slide_mode.alpha * slide_value(s[li], self.intervals, sig, footprint[li])
        elif slide_mode == "pattern":
            sig = np.sqrt(spec.defocus_px**2 + extra_sigma[li] ** 2)
            val[li] = slide_value(s[li], self.intervals, sig, footprint[li])
        elif slide_mode == "white":
            val[li] = 1.0
        else:  # black / off
            return np.zeros(len(P)), lit, s
        black = 1.0 / spec.contrast
        d0 = np.linalg.norm(self.subject_centre - pr.C)
        beam = pr.beam(s, r)
        E = (
            self.config.light.projector_power
            * beam
            * (black + (1 - black) * val)
            * (d0 / dist) ** 2
            * np.clip(cos, 0, None)
        )
        return np.where(lit, E, 0.0), lit, s

    def backdrop(self, cam: PinholeCamera):
        """Plane (point, normal) behind the subject as seen from ``cam``.

        Parameters
        ----------
        cam : PinholeCamera

        Returns
        -------
        point : (3,) float64
            A point of the plane, mm, rig frame.
        normal : (3,) float64
            Unit normal, towards the subject.
        """
        if cam.name == "side":  # a wall beyond the subject, across the side camera's view
            axis = np.array([-1.0, 0.0, 0.0])
            dist = 700.0
        else:  # one cloth or wall behind the subject, square to the rig's axis
            axis = np.array([0.0, 0.0, 1.0])
            dist = self.backdrop_distance_mm
        return self.subject_centre + axis * dist, -axis

    # ---------------------------------------------------------------- images --------------
    def render_linear(self, cam: PinholeCamera, slide_mode="pattern") -> np.ndarray:
        """Linear-light RGB image (H, W, 3) float32 of one camera (before the sensor).

        ``slide_mode`` is ``"pattern"``, ``"white"``, ``"off"`` or a slide image; a slide
        that is the stripe slide with its white at a lower level ``v`` (an intensity-scaled
        slide, white level ``alpha = v / 255``) is rendered analytically like the pattern,
        its white light scaled by ``alpha`` (the projector's black level stays).

        Parameters
        ----------
        cam : PinholeCamera
        slide_mode : str or ndarray
            What the projector shows.

        Returns
        -------
        (H, W, 3) float32
            Linear light, 1.0 = saturation at exposure 1.
        """
        slide_mode = self._scaled_pattern(slide_mode)
        H, W = cam.height, cam.width
        hits = self.trace(cam)
        light = self.config.light
        pr = self.rig.projector
        # the backdrop for the pixels that miss the subject
        miss = np.flatnonzero(hits.tri < 0)
        dirs_m = self.rays(cam)[miss]
        q0, qn = self.backdrop(cam)
        denom = dirs_m @ qn
        tb = ((q0 - cam.C) @ qn) / np.where(np.abs(denom) < 1e-9, 1e-9, denom)
        Pb = cam.C + dirs_m * tb[:, None]
        del dirs_m
        # slide coordinate map -> each pixel's footprint on the slide
        proj_h = pr.project(hits.P)
        proj_b = pr.project(Pb)
        smap = np.full(H * W, np.nan)
        smap[hits.index] = np.where(proj_h[2] > 0, proj_h[0], np.nan)
        smap[miss] = np.where(proj_b[2] > 0, proj_b[0], np.nan)
        smap_hw = smap.reshape(H, W)
        gu = _local_slope(smap_hw, axis=1).ravel()
        gv = _local_slope(smap_hw, axis=0).ravel()
        del smap, smap_hw
        img = np.zeros((H * W, 3), dtype=np.float32)
        proj_rgb = np.array([1.0, 0.98, 0.95], dtype=np.float32)
        amb_rgb = np.array([1.0, 0.93, 0.82], dtype=np.float32)
        # subject
        ih = hits.index
        E, lit, _ = self.projector_light(
            hits.P, hits.N, hits.Ng, slide_mode, gv[ih] / np.sqrt(12.0), gu[ih], proj_h
        )
        hits.lit = lit
        amb = light.ambient * (0.62 + 0.38 * (-hits.N[:, 1]))
        alb = self.albedo(hits)
        img[ih] = alb * (
            E[:, None].astype(np.float32) * proj_rgb + amb[:, None].astype(np.float32) * amb_rgb
        )
        del E, alb
        # backdrop (black cloth; a grey wall behind the side view)
        Eb, _, _ = self.projector_light(
            Pb, qn, qn, slide_mode, gv[miss] / np.sqrt(12.0), gu[miss], proj_b
        )
        ambb = light.ambient * (0.62 + 0.38 * (-qn[1]))
        rng = np.random.default_rng([self.seed, 99, _ROLE_IDS.get(cam.name, 9)])
        if cam.name == "side":
            albb = (0.35 * np.array([0.95, 0.97, 1.0])).astype(np.float32)[None, :]
        else:
            grain = (
                1.0
                + np.float32(light.backdrop_grain)
                * rng.standard_normal(len(miss), dtype=np.float32).clip(-2, 2)
            )[:, None]
            albb = (
                np.float32(light.backdrop_albedo)
                * grain
                * np.array([1.0, 0.97, 1.02], dtype=np.float32)
            )
        img[miss] = albb * (Eb[:, None].astype(np.float32) * proj_rgb + np.float32(ambb) * amb_rgb)
        img_hw = img.reshape(H, W, 3)
        if self.config.sensor.edge_samples:
            self._antialias_edges(cam, img_hw, hits, slide_mode, gu, gv)
        return img_hw

    def _scaled_pattern(self, slide_mode):
        """The stripe slide at white level ``v`` < 255 -> :class:`ScaledPattern`.

        Anything else is returned unchanged.
        """
        if not isinstance(slide_mode, np.ndarray) or slide_mode.shape[:2] != self._slide.shape:
            return slide_mode
        grey = slide_mode if slide_mode.ndim == 2 else slide_mode[..., 0]
        if slide_mode.ndim == 3 and not all(
            np.array_equal(grey, slide_mode[..., c]) for c in range(1, slide_mode.shape[2])
        ):
            return slide_mode
        white = self._slide > 0
        v = grey[white]
        if not v.size or grey[~white].any() or not (v == v.flat[0]).all() or not v.flat[0]:
            return slide_mode
        return ScaledPattern(float(v.flat[0]) / 255.0)

    def _antialias_edges(self, cam, img, hits, slide_mode, gu, gv) -> None:
        """Re-shade silhouette and occlusion-edge pixels as the mean of a 2x2 sub-pixel grid.

        Stripes are already alias-free (analytic footprint); this removes the staircase of
        geometric edges (the torso's outline, the fold's occluding contour), which the side
        view's contour measurement needs at sub-pixel level.
        """
        H, W = cam.height, cam.width
        hit = (hits.tri >= 0).reshape(H, W)
        depth = np.full(H * W, np.inf)
        depth[hits.index] = np.linalg.norm(hits.P - cam.C, axis=1)
        depth = depth.reshape(H, W)
        edge = np.zeros((H, W), dtype=bool)
        with np.errstate(invalid="ignore"):
            for axis in (0, 1):
                e = (hit != np.roll(hit, 1, axis)) | (np.abs(depth - np.roll(depth, 1, axis)) > 8.0)
                if axis == 0:
                    e[0, :] = False
                else:
                    e[:, 0] = False
                edge |= e | np.roll(e, -1, axis)
        idx = np.flatnonzero(edge.ravel())
        if not len(idx):
            return
        off = np.array([[-0.25, -0.25], [0.25, -0.25], [-0.25, 0.25], [0.25, 0.25]])
        cols = ((idx % W)[None, :] + off[:, 0:1]).ravel()
        rows = ((idx // W)[None, :] + off[:, 1:2]).ravel()
        parent = np.tile(idx, len(off))
        dirs = cam.pixel_rays(cols, rows)
        sub = self.intersect(cam.C, dirs)
        light = self.config.light
        proj_rgb = np.array([1.0, 0.98, 0.95], dtype=np.float32)
        amb_rgb = np.array([1.0, 0.93, 0.82], dtype=np.float32)
        rad = np.zeros((len(dirs), 3), dtype=np.float32)
        gpu, gpv = 0.5 * gu[parent], 0.5 * gv[parent]
        si = sub.index
        if len(si):
            E, _, _ = self.projector_light(
                sub.P, sub.N, sub.Ng, slide_mode, gpv[si] / np.sqrt(12.0), gpu[si]
            )
            amb = light.ambient * (0.62 + 0.38 * (-sub.N[:, 1]))
            alb = self.albedo(sub)
            rad[si] = alb * (
                E[:, None].astype(np.float32) * proj_rgb + amb[:, None].astype(np.float32) * amb_rgb
            )
        mi = np.flatnonzero(sub.tri < 0)
        if len(mi):
            q0, qn = self.backdrop(cam)
            dm = dirs[mi]
            denom = dm @ qn
            tb = ((q0 - cam.C) @ qn) / np.where(np.abs(denom) < 1e-9, 1e-9, denom)
            Pb = cam.C + dm * tb[:, None]
            Eb, _, _ = self.projector_light(
                Pb, qn, qn, slide_mode, gpv[mi] / np.sqrt(12.0), gpu[mi]
            )
            ambb = light.ambient * (0.62 + 0.38 * (-qn[1]))
            if cam.name == "side":
                albb = (0.35 * np.array([0.95, 0.97, 1.0])).astype(np.float32)[None, :]
            else:
                albb = (
                    np.float32(light.backdrop_albedo)
                    * np.array([1.0, 0.97, 1.02], dtype=np.float32)[None, :]
                )
            rad[mi] = albb * (
                Eb[:, None].astype(np.float32) * proj_rgb + np.float32(ambb) * amb_rgb
            )
        img.reshape(-1, 3)[idx] = rad.reshape(len(off), len(idx), 3).mean(axis=0)

    def albedo(self, hits: ViewHits) -> np.ndarray:
        """Linear-RGB albedo at a view's hit points.

        Parameters
        ----------
        hits : ViewHits

        Returns
        -------
        (N, 3) float32
            One row per hit (``hits.index``).
        """
        nh = len(hits.index)
        if self.skin is None:
            return np.full((nh, 3), self.config.plane.albedo, dtype=np.float32)
        f = self.F[hits.tri[hits.index]]
        w = hits.bary.astype(np.float32)
        va = self._vertex_albedo
        alb = va[f[:, 0]] * w[:, 0:1] + va[f[:, 1]] * w[:, 1:2] + va[f[:, 2]] * w[:, 2:3]
        sel = np.flatnonzero(self._face_marked[hits.tri[hits.index]])
        if len(sel):
            Pm = (hits.P[sel] - self.t_mw) @ self.R_mw
            alb[sel] = self.skin.apply_marks(Pm, alb[sel].astype(np.float64)).astype(np.float32)
        return alb

    def sensor(
        self, linear: np.ndarray, cam: PinholeCamera, rng: np.random.Generator, output: str = "jpeg"
    ) -> np.ndarray:
        """Linear RGB (H, W, 3) -> a camera's BGR like a DSLR.

        Exposure, vignetting, blur, noise, white balance, tone curve. A grey (H, W) image
        gives a grey (H, W) result (same noise model, no white balance).

        Parameters
        ----------
        linear : (H, W, 3) or (H, W) float32, linear light, 1.0 = saturation at exposure 1
        cam : PinholeCamera
            Its name picks the per-camera :class:`~bctscan.sim.SensorOverride`.
        rng : numpy Generator
        output : {"jpeg", "png16", "tiff12"}
            ``"jpeg"``: uint8 0-255; ``"png16"``: uint16 0-65535; ``"tiff12"``: uint16 0-4095.

        Returns
        -------
        (H, W, 3) BGR or (H, W) grey ndarray, uint8 or uint16
        """
        return dslr_image(
            linear,
            cam,
            rng,
            output,
            config=self.config,
            camera_stops=self.camera_stops.get(cam.name, 0.0),
            cache=self._rays,
        )

    def output_format(self, role: str) -> str:
        """File format of a camera's scene images.

        ``SensorParams.output`` for the stereo pair, JPEG for the side camera.

        Parameters
        ----------
        role : str
            ``"left"``, ``"right"`` or ``"side"``.

        Returns
        -------
        {"jpeg", "png16", "tiff12"}
        """
        return self.config.sensor.output if role in ("left", "right") else "jpeg"

    def suffix(self, role: str) -> str:
        """File suffix of a camera's scene images (``.jpg``, ``.png``, ``.tif``).

        Parameters
        ----------
        role : str
            ``"left"``, ``"right"`` or ``"side"``.

        Returns
        -------
        str
        """
        return {"jpeg": ".jpg", "png16": ".png", "tiff12": ".tif"}[self.output_format(role)]

    def render(self, role: str, slide_mode="pattern") -> np.ndarray:
        """Render one camera to a BGR image.

        Parameters
        ----------
        role : str
            ``"left"``, ``"right"`` or ``"side"``.
        slide_mode : str or ndarray
            What the projector shows (see :meth:`render_linear`).

        Returns
        -------
        (H, W, 3) ndarray
            uint8, or uint16 for a high-bit-depth :meth:`output_format`.
        """
        cam = getattr(self.rig, role)
        lin = self.render_linear(cam, slide_mode)
        rng = np.random.default_rng([self.seed, _ROLE_IDS[role], 17])
        return self.sensor(lin, cam, rng, self.output_format(role))

    def encode(self, img: np.ndarray, role: str | None = None) -> bytes:
        """File bytes of a rendered image.

        8-bit images as JPEG (the role's quality), 16-bit ones as the role's PNG or TIFF.

        Parameters
        ----------
        img : (H, W, 3) or (H, W) uint8 or uint16
            As :meth:`render` gives.
        role : str, optional
            The camera, for its per-camera JPEG quality and 16-bit format.

        Returns
        -------
        bytes
        """
        if img.dtype == np.uint8:
            ov = self.config.sensor.override(role or "")
            q = (
                self.config.sensor.jpeg_quality
                if ov is None or ov.jpeg_quality is None
                else ov.jpeg_quality
            )
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
        else:
            if self.output_format(role or "") == "jpeg":
                raise ValueError(f"a {img.dtype} image of camera {role!r} cannot be saved as JPEG")
            ok, buf = cv2.imencode(self.suffix(role or ""), img)
        assert ok
        return buf.tobytes()


def _sample_bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``img`` (H, W) float32 at continuous pixel coordinates (N,), 0 outside.

    cv2.remap takes maps under 32767 px a side, so the N points go in rows of 4096.
    """
    n = len(x)
    w = 4096
    rows = max(1, -(-n // w))
    mx = np.full(rows * w, -10.0, dtype=np.float32)
    my = np.full(rows * w, -10.0, dtype=np.float32)
    mx[:n], my[:n] = x, y
    out = cv2.remap(
        img,
        mx.reshape(rows, w),
        my.reshape(rows, w),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
    )
    return out.ravel()[:n].astype(np.float64)


def _local_slope(m: np.ndarray, axis: int) -> np.ndarray:
    """|d m / d pixel| along ``axis``, the smaller of the one-sided differences (NaN-aware)."""
    d = np.abs(np.diff(m, axis=axis))
    pad = [(0, 0), (0, 0)]
    pad[axis] = (1, 0)
    back = np.pad(d, pad, constant_values=np.nan)
    pad[axis] = (0, 1)
    fwd = np.pad(d, pad, constant_values=np.nan)
    g = np.fmin(back, fwd)
    g = np.where(np.isfinite(g), g, 0.6)
    return np.clip(g, 0.0, 30.0)
