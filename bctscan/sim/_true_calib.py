"""The exact stereo calibration of a virtual rig, from the rig's own truth.

With it a test can run the reconstruction on a virtual capture without the error a
chessboard calibration adds, and so tell reconstruction error from calibration error.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from bctscan.calib import DEFAULT_ALPHA
from bctscan.calib._format import StereoCalibration
from bctscan.errors import InputError


def _rig_truth(source):
    from bctscan.rig._capture_folder import RIG_PROFILE
    from bctscan.rig._profile import RigProfile
    from bctscan.sim._camera import RigGeometryTruth, build_rig

    render = sys.modules.get("bctscan.sim._render")  # a World exists only once it is loaded
    if render is not None and isinstance(source, render.World):
        return source.rig
    if isinstance(source, RigGeometryTruth):
        return source
    path = Path(getattr(source, "path", source))
    if not (path / RIG_PROFILE).is_file():
        raise InputError(f"{path} has no {RIG_PROFILE}; pass a virtual capture folder or a World")
    # rig.json is the scaled profile the renderer used; the cameras do not depend on the subject
    return build_rig(RigProfile.load(path / RIG_PROFILE))


def true_calibration(source, alpha: float = DEFAULT_ALPHA) -> StereoCalibration:
    """The stereo calibration a perfect chessboard session would give.

    Parameters
    ----------
    source : path, CaptureFolder, World or RigGeometryTruth
        A virtual capture folder (its ``rig.json``: the rig profile, already scaled to the
        rendered image size), or the world that rendered it.
    alpha : float
        ``cv2.stereoRectify`` free scaling, as in :func:`bctscan.calib.calibrate_stereo`
        (no ``CALIB_ZERO_DISPARITY``: each rectified image keeps its own principal point).

    Returns
    -------
    StereoCalibration
        True ``K1 D1 K2 D2`` (px; OpenCV's 5-term distortion), ``R, T`` with
        ``x_right = R x_left + T`` (mm), the rectification for ``alpha``, ``rms_px = 0``
        and ``quality["source"] = "virtual rig truth"``.

    Raises
    ------
    InputError
        If the folder has no ``rig.json``, or the two cameras differ in image size.

    Examples
    --------
    >>> calib = true_calibration("capture")  # doctest: +SKIP
    >>> rec = bctscan.recon.reconstruct(left, right, calib)  # doctest: +SKIP
    """
    rig = _rig_truth(source)
    L, Rc = rig.left, rig.right
    if (L.width, L.height) != (Rc.width, Rc.height):
        raise InputError(
            f"left and right cameras differ in size: {L.width}x{L.height} vs "
            f"{Rc.width}x{Rc.height}; "
            "a stereo calibration needs one image size"
        )
    R, T = rig.stereo_extrinsics()
    size = (L.width, L.height)
    K1, D1, K2, D2 = (np.asarray(a, dtype=np.float64).copy() for a in (L.K, L.D, Rc.K, Rc.D))
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        K1, D1, K2, D2, size, R, T.reshape(3, 1), flags=0, alpha=alpha
    )
    return StereoCalibration(
        image_size=size,
        K1=K1,
        D1=D1,
        K2=K2,
        D2=D2,
        R=R,
        T=np.asarray(T, float).ravel(),
        R1=R1,
        R2=R2,
        P1=P1,
        P2=P2,
        Q=Q,
        rms_px=0.0,
        model="standard",
        rectify_alpha=float(alpha),
        quality={"source": "virtual rig truth"},
    )
