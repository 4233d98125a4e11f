"""Pinhole cameras with OpenCV (Brown–Conrady) distortion, and the rig's true geometry.

Conventions: OpenCV. A camera frame has x right, y down, z forward; pixel ``(col, row)`` has
its centre at integer coordinates; ``x_cam = R @ (X_world - C)``. The rig ("world") frame is
centred between the two cameras, x right, y down, z forward (towards the subject).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bctscan.rig._profile import CameraSpec, ProjectorSpec, RigProfile


def distort_normalized(
    x: np.ndarray, y: np.ndarray, D: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Apply OpenCV's 5-term distortion (k1, k2, p1, p2, k3) to normalised coordinates.

    Parameters
    ----------
    x, y : (...) float64
        Undistorted normalised image coordinates (``X / Z``, ``Y / Z``), unitless.
    D : (5,) float64
        OpenCV distortion coefficients k1 k2 p1 p2 k3.

    Returns
    -------
    xd, yd : (...) float64
        The distorted normalised coordinates.
    """
    k1, k2, p1, p2, k3 = (float(v) for v in D)
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def undistort_normalized(
    xd: np.ndarray, yd: np.ndarray, D: np.ndarray, iterations: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`distort_normalized` exactly (Newton's method, float64).

    Converges to machine precision within a few iterations for lens distortions of
    photographic size; the round trip error is far below 1e-6 px. Works in cache-sized
    chunks.

    Parameters
    ----------
    xd, yd : (...) array_like
        Distorted normalised image coordinates, unitless; broadcast against each other.
    D : (5,) float64
        OpenCV distortion coefficients k1 k2 p1 p2 k3.
    iterations : int
        Most Newton steps per chunk (it stops early once converged).

    Returns
    -------
    x, y : (...) float64
        The undistorted normalised coordinates, in the broadcast shape of ``xd`` and ``yd``.
    """
    xd = np.asarray(xd, dtype=np.float64)
    yd = np.asarray(yd, dtype=np.float64)
    if not np.any(np.asarray(D, dtype=np.float64)):
        return xd.copy(), yd.copy()
    shape = np.broadcast_shapes(xd.shape, yd.shape)
    xf = np.broadcast_to(xd, shape).ravel()
    yf = np.broadcast_to(yd, shape).ravel()
    x = np.empty_like(xf)
    y = np.empty_like(yf)
    step = 1 << 16
    for a in range(0, len(xf), step):
        x[a : a + step], y[a : a + step] = _undistort_chunk(
            xf[a : a + step], yf[a : a + step], D, iterations
        )
    return x.reshape(shape), y.reshape(shape)


def _undistort_chunk(xd, yd, D, iterations):
    k1, k2, p1, p2, k3 = (float(v) for v in D)
    r2 = xd * xd + yd * yd
    x = xd / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    y = yd / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        a = radial + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
        d = radial + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
        det = a * d - b * b
        x = x - (d * fx - b * fy) / det
        y = y - (a * fy - b * fx) / det
        if max(np.abs(fx).max(initial=0.0), np.abs(fy).max(initial=0.0)) < 1e-14:
            break
    return x, y


#: The default ``down_hint`` of :func:`look_rotation`: world +y.
_DOWN = np.array([0.0, 1.0, 0.0])


def look_rotation(forward: np.ndarray, down_hint: np.ndarray = _DOWN) -> np.ndarray:
    """World-to-camera rotation ``R``: camera z along ``forward``, y as close to ``down_hint``.

    Parameters
    ----------
    forward : (3,) float64
        Viewing direction in the world frame (any length).
    down_hint : (3,) float64
        Direction the camera's y axis (image down) should lean towards; world +y by default.

    Returns
    -------
    (3, 3) float64
        Rows: the camera's x, y, z axes in world coordinates.
    """
    z = np.asarray(forward, dtype=np.float64)
    z = z / np.linalg.norm(z)
    y = down_hint - np.dot(down_hint, z) * z
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return np.stack([x, y, z])  # rows: camera axes in world coordinates


@dataclass
class PinholeCamera:
    """A distorted pinhole camera placed in the rig frame.

    Attributes
    ----------
    K : (3, 3) float64, px
    D : (5,) float64, OpenCV k1 k2 p1 p2 k3
    R : (3, 3) float64, world-to-camera rotation
    C : (3,) float64, camera centre in the world (rig) frame, mm
    width, height : int, px
    """

    K: np.ndarray
    D: np.ndarray
    R: np.ndarray
    C: np.ndarray
    width: int
    height: int
    name: str = ""

    @classmethod
    def from_spec(
        cls, spec: CameraSpec, R: np.ndarray, C: np.ndarray, name: str = ""
    ) -> PinholeCamera:
        """The camera a profile's spec describes, placed at ``C`` with rotation ``R``.

        Parameters
        ----------
        spec : CameraSpec
            Focal length, image size, principal point offset and distortion.
        R : (3, 3) float64
            World-to-camera rotation.
        C : (3,) float64
            Camera centre in the rig frame, mm.
        name : str
            Role of the camera (``"left"``, ``"right"``, ``"side"``).

        Returns
        -------
        PinholeCamera
        """
        f = spec.focal_px
        cx = (spec.width - 1) / 2.0 + spec.principal_offset_px[0]
        cy = (spec.height - 1) / 2.0 + spec.principal_offset_px[1]
        K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
        return cls(
            K,
            np.asarray(spec.distortion, dtype=np.float64),
            np.asarray(R, float),
            np.asarray(C, float),
            spec.width,
            spec.height,
            name,
        )

    @property
    def t(self) -> np.ndarray:
        """Translation of ``x_cam = R X + t``.

        Returns
        -------
        (3,) float64
            ``-R @ C``, mm.
        """
        return -self.R @ self.C

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        """World points to camera coordinates.

        Parameters
        ----------
        X : (..., 3) array_like
            Points in the rig frame, mm.

        Returns
        -------
        (..., 3) float64
            The same points in the camera frame, mm.
        """
        return (np.asarray(X, dtype=np.float64) - self.C) @ self.R.T

    def project(
        self, X: np.ndarray, *, distort: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project world points to pixels.

        Parameters
        ----------
        X : (..., 3) array_like
            Points in the rig frame, mm.
        distort : bool
            Apply the lens distortion (else the ideal pinhole).

        Returns
        -------
        col, row : (...) float64, px
        z : (...) float64, depth along the optical axis, mm (<= 0: behind the camera)
        """
        Xc = self.to_camera(X)
        z = Xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xn, yn = Xc[..., 0] / z, Xc[..., 1] / z
        if distort:
            xn, yn = distort_normalized(xn, yn, self.D)
        return self.K[0, 0] * xn + self.K[0, 2], self.K[1, 1] * yn + self.K[1, 2], z

    def pixel_rays(self, col: np.ndarray, row: np.ndarray) -> np.ndarray:
        """Unit ray directions (world frame) through pixel coordinates (exact undistortion).

        Parameters
        ----------
        col, row : (...) array_like
            Pixel coordinates, px (pixel centres at integers).

        Returns
        -------
        (..., 3) float64
            Unit directions in the rig frame.
        """
        xd = (np.asarray(col, dtype=np.float64) - self.K[0, 2]) / self.K[0, 0]
        yd = (np.asarray(row, dtype=np.float64) - self.K[1, 2]) / self.K[1, 1]
        x, y = undistort_normalized(xd, yd, self.D)
        d = np.stack([x, y, np.ones_like(x)], axis=-1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d @ self.R  # camera -> world: R^T d

    def grid_rays(self) -> np.ndarray:
        """World ray directions through every pixel centre.

        Returns
        -------
        (H, W, 3) float64
            Unit directions in the rig frame.
        """
        rows, cols = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        return self.pixel_rays(cols, rows)


@dataclass
class ProjectorModel:
    """The projector as an inverse pinhole: slide column ``s`` in [0, width) covers pixel floor(s).

    ``R`` already holds the roll about the optical axis (:func:`build_rig`); the lens's
    radial distortion (``spec.distortion_k1``) is applied in :meth:`project`.
    """

    spec: ProjectorSpec
    R: np.ndarray
    C: np.ndarray

    @property
    def f(self) -> float:
        """Focal length, slide px.

        Returns
        -------
        float
        """
        return (self.spec.width / 2.0) / np.tan(np.radians(self.spec.horizontal_fov_deg) / 2.0)

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World points to the slide coordinates that light them.

        Parameters
        ----------
        X : (..., 3) float64, mm, rig frame

        Returns
        -------
        s, r : (...) float64
            Continuous slide column and row, slide px (pixel ``c`` covers ``[c, c + 1)``),
            through the lens distortion.
        z : (...) float64
            Depth along the projector's optical axis, mm (<= 0: behind it).
        """
        X = np.asarray(X, dtype=np.float64)
        dx, dy, dz = X[..., 0] - self.C[0], X[..., 1] - self.C[1], X[..., 2] - self.C[2]
        R = self.R
        z = R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz
        w2, h2 = self.spec.width / 2.0, self.spec.height / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            iz = self.f / z
            s = (R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz) * iz + w2
            r = (R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz) * iz + h2
        k1 = self.spec.distortion_k1
        if k1:
            f = self.f
            g = 1.0 + k1 * (((s - w2) / f) ** 2 + ((r - h2) / f) ** 2)
            s = w2 + (s - w2) * g
            r = h2 + (r - h2) * g
        return s, r, z

    def beam(self, s: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Relative brightness of the beam: 1 at the centre, ``1 - hotspot`` at the side edges.

        A Gaussian core (sigma one third of the half-width) on a flat floor, as a cheap
        projector's lamp and condenser give.

        Parameters
        ----------
        s, r : (...) float64
            Slide column and row, slide px (as :meth:`project` gives).

        Returns
        -------
        (...) float64
            Relative brightness in ``[1 - hotspot, 1]``.
        """
        half = self.spec.width / 2.0
        rho2 = ((s - half) / half) ** 2 + ((r - self.spec.height / 2.0) / half) ** 2
        hs = self.spec.hotspot
        return (1.0 - hs) + hs * np.exp(-4.5 * rho2)


@dataclass
class RigGeometryTruth:
    """The true placement of every device (world = rig frame)."""

    left: PinholeCamera
    right: PinholeCamera
    side: PinholeCamera | None
    projector: ProjectorModel

    def stereo_extrinsics(self) -> tuple[np.ndarray, np.ndarray]:
        """``R, T`` with ``x_right = R x_left + T`` (mm).

        Returns
        -------
        R : (3, 3) float64
        T : (3,) float64, mm
        """
        R = self.right.R @ self.left.R.T
        T = self.right.R @ (self.left.C - self.right.C)
        return R, T

    def relative(self, cam: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
        """``R, T`` with ``x_cam = R x_left + T``.

        Parameters
        ----------
        cam : PinholeCamera
            A camera of this rig.

        Returns
        -------
        R : (3, 3) float64
        T : (3,) float64, mm
        """
        return cam.R @ self.left.R.T, cam.R @ (self.left.C - cam.C)

    def world_to_left(self, X: np.ndarray) -> np.ndarray:
        """Rig-frame points in the left camera's frame (the ground truth's frame).

        Parameters
        ----------
        X : (..., 3) array_like
            Points in the rig frame, mm.

        Returns
        -------
        (..., 3) float64
            The same points in the left camera frame, mm.
        """
        return self.left.to_camera(X)


def build_rig(profile: RigProfile, subject_centre: np.ndarray | None = None) -> RigGeometryTruth:
    """Place the cameras and projector as the profile says.

    The cameras stand at ``x = -+baseline / 2``, toed in (by ``toe_in_deg`` or to converge at
    the standoff); the projector at ``projector_offset_mm``, aimed at the convergence point;
    the side camera ``side_camera_distance_mm`` to the right of ``subject_centre`` (default:
    the convergence point), looking at it along -x. The projector is then rolled about its
    optical axis by ``roll_deg`` (clockwise seen from behind it for positive angles).

    Parameters
    ----------
    profile : RigProfile
        Cameras, projector and their geometry.
    subject_centre : (3,) float64, optional
        Point the side camera looks at, rig frame, mm; default the convergence point.

    Returns
    -------
    RigGeometryTruth
        The placed cameras and projector.
    """
    g = profile.geometry
    half = g.baseline_mm / 2.0
    toe = np.degrees(np.arctan2(half, g.standoff_mm)) if g.toe_in_deg is None else g.toe_in_deg
    cams = {}
    for name, sign, spec in (("left", -1.0, profile.left), ("right", 1.0, profile.right)):
        a = np.radians(toe) * -sign  # left camera turns towards +x
        fwd = np.array([np.sin(a), 0.0, np.cos(a)])
        cams[name] = PinholeCamera.from_spec(
            spec, look_rotation(fwd), np.array([sign * half, 0.0, 0.0]), name
        )
    target = np.array([0.0, 0.0, g.standoff_mm])
    Cp = np.asarray(g.projector_offset_mm, dtype=np.float64)
    Rp = look_rotation(target - Cp)
    if profile.projector.roll_deg:
        # the device's x axis turns towards its y axis (down): clockwise seen from behind
        c, sn = (
            np.cos(np.radians(profile.projector.roll_deg)),
            np.sin(np.radians(profile.projector.roll_deg)),
        )
        Rp = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]]) @ Rp
    proj = ProjectorModel(profile.projector, Rp, Cp)
    side = None
    if profile.side is not None:
        centre = target if subject_centre is None else np.asarray(subject_centre, float)
        Cs = centre + np.array([g.side_camera_distance_mm, 0.0, 0.0])
        side = PinholeCamera.from_spec(profile.side, look_rotation(centre - Cs), Cs, "side")
    return RigGeometryTruth(cams["left"], cams["right"], side, proj)
