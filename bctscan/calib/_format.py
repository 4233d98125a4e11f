"""The stereo calibration file: intrinsics, distortion, extrinsics, rectification, quality."""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bctscan._json import read_json
from bctscan._models import check_schema_version
from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes

#: Schema of the calibration file this bctscan writes, and the newest it reads; raised when a
#: field changes meaning or is removed (older files are read as they are: new fields default).
CALIBRATION_SCHEMA_VERSION = 1

_MATRICES = {
    "K1": (3, 3),
    "D1": (5,),
    "K2": (3, 3),
    "D2": (5,),
    "R": (3, 3),
    "T": (3,),
    "R1": (3, 3),
    "R2": (3, 3),
    "P1": (3, 4),
    "P2": (3, 4),
    "Q": (4, 4),
}

#: Distortion vectors may hold any of OpenCV's lengths (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4
#: [tx ty]]]]); 5 is the default Brown-Conrady model, 8 the rational one.
_DISTORTION = ("D1", "D2")
_DISTORTION_LENGTHS = (4, 5, 8, 12, 14)


@dataclass
class StereoCalibration:
    """A calibrated stereo pair, OpenCV conventions, lengths in mm.

    Attributes
    ----------
    image_size : (int, int)
        Width, height of the images it applies to, px.
    K1, K2 : (3, 3) float64
        Left/right camera matrices, px.
    D1, D2 : (5,) float64, or (4,), (8,), (12,), (14,)
        Distortion k1, k2, p1, p2, k3 (OpenCV order; longer vectors add k4 k5 k6 of the
        rational model, then thin-prism and tilt terms). Any OpenCV function taking
        ``distCoeffs`` accepts them as they are.
    R : (3, 3) float64, T : (3,) float64
        Rotation and translation (mm) taking left-camera coordinates to right-camera ones:
        ``x_right = R @ x_left + T``.
    R1, R2, P1, P2, Q : rectification from ``cv2.stereoRectify`` (alpha as saved in
        ``rectify_alpha``). Calibrations made by ``bctscan calibrate`` do not use
        ``CALIB_ZERO_DISPARITY`` (the cameras converge), so ``P2[0, 2]`` may differ from
        ``P1[0, 2]``; ``Q`` and ``cv2.triangulatePoints(P1, P2, ...)`` account for it.
    rms_px : float
        Stereo reprojection RMS, px.
    per_view_rms_px : list of float
    board : dict
        ``{"cols": int, "rows": int, "square_mm": float}`` (inner corners).
    views_used, views_rejected : list of str
        File names of the left images of the pairs used / not used; a rejected entry reads
        ``"left07.jpg: board not found in the right image"``.
    model : str
        Lens model the calibration was estimated with (``"standard"``, ``"opencv-sample"``).
    rectify_alpha : float
        The ``alpha`` passed to ``cv2.stereoRectify`` for R1 R2 P1 P2 Q.
    quality : dict
        Extra diagnostics (per-camera RMS, epipolar error, image coverage, ...).
    uncertainty : dict
        One standard deviation per estimated parameter, from the fit's Jacobian
        (:func:`bctscan.calib._uncertainty.stereo_uncertainty`): ``{"left": {"fx", "fy",
        "cx", "cy"} px and {"k1", "k2", "p1", "p2", "k3"}, "right": ..., "baseline_mm",
        "T_mm": [3], "rotation_deg": [3], "residual_std_px", "dof"}``; ``None`` for a
        parameter the views do not constrain. Empty in files written before it was saved.
    """

    image_size: tuple[int, int]
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    rms_px: float
    per_view_rms_px: list[float] = field(default_factory=list)
    board: dict[str, Any] = field(default_factory=dict)
    views_used: list[str] = field(default_factory=list)
    views_rejected: list[str] = field(default_factory=list)
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.UTC).isoformat())
    model: str = "standard"
    rectify_alpha: float = 0.0
    quality: dict[str, Any] = field(default_factory=dict)
    uncertainty: dict[str, Any] = field(default_factory=dict)

    @property
    def baseline_mm(self) -> float:
        """The distance between the two cameras' centres, mm.

        Returns
        -------
        float
            ``|T|``.
        """
        return float(np.linalg.norm(self.T))

    @property
    def id(self) -> str:
        """Stable content id (first 16 hex of SHA-256 of the matrices).

        Returns
        -------
        str
            16 hex digits; the same matrices give the same id.
        """
        h = hashlib.sha256()
        for name in _MATRICES:
            h.update(np.ascontiguousarray(getattr(self, name), dtype=np.float64).tobytes())
        return h.hexdigest()[:16]

    def to_dict(self) -> dict[str, Any]:
        """The calibration as a JSON-ready dict (what :meth:`save` writes).

        Returns
        -------
        dict
            ``schema_version``, ``kind``, ``id``, the matrices as nested lists, the image size,
            RMS, board, views, quality and uncertainty.
        """
        d = {
            "schema_version": CALIBRATION_SCHEMA_VERSION,
            "kind": "bctscan-stereo-calibration",
            "id": self.id,
            "created": self.created,
            "image_size": list(self.image_size),
            "rms_px": float(self.rms_px),
            "per_view_rms_px": [float(v) for v in self.per_view_rms_px],
            "board": self.board,
            "views_used": list(self.views_used),
            "views_rejected": list(self.views_rejected),
            "baseline_mm": self.baseline_mm,
            "model": self.model,
            "rectify_alpha": float(self.rectify_alpha),
            "quality": self.quality,
            "uncertainty": self.uncertainty,
        }
        for name in _MATRICES:
            d[name] = np.asarray(getattr(self, name), dtype=np.float64).tolist()
        return d

    def save(self, path: str | Path) -> None:
        """Write as JSON, atomically.

        Parameters
        ----------
        path : str or Path
            The JSON file to write (replaced in one step).
        """
        atomic_write_bytes(path, json.dumps(self.to_dict(), indent=2).encode())

    @classmethod
    def from_dict(cls, d: dict[str, Any], *, source: str = "calibration") -> StereoCalibration:
        """A calibration from the dict :meth:`to_dict` makes, every matrix checked.

        Parameters
        ----------
        d : dict
            The parsed JSON.
        source : str
            What to call it in messages (e.g. ``"calibration calib.json"``).

        Returns
        -------
        StereoCalibration
            The calibration.

        Raises
        ------
        InputError
            Not a bctscan calibration, written by a newer bctscan (a newer schema version), a
            matrix of the wrong shape or not finite, a field missing.
        """
        if not isinstance(d, dict) or d.get("kind") != "bctscan-stereo-calibration":
            raise InputError(
                f"{source} is not a bctscan stereo calibration; create one with 'bctscan calibrate'"
            )
        check_schema_version(d, CALIBRATION_SCHEMA_VERSION, what=source)
        try:
            mats = {}
            for name, expected in _MATRICES.items():
                a = np.asarray(d[name], dtype=np.float64)
                shape = expected
                if name in _DISTORTION and a.ndim == 1 and len(a) in _DISTORTION_LENGTHS:
                    shape = a.shape
                if a.shape != shape:
                    raise InputError(f"{source}: {name} has shape {a.shape}, expected {shape}")
                if not np.all(np.isfinite(a)):
                    raise InputError(f"{source}: {name} holds non-finite values")
                mats[name] = a
            w, h = (int(v) for v in d["image_size"])
            return cls(
                image_size=(w, h),
                rms_px=float(d["rms_px"]),
                per_view_rms_px=list(d.get("per_view_rms_px", [])),
                board=dict(d.get("board", {})),
                views_used=list(d.get("views_used", [])),
                views_rejected=list(d.get("views_rejected", [])),
                created=str(d.get("created", "")),
                model=str(d.get("model", "standard")),
                rectify_alpha=float(d.get("rectify_alpha", 0.0)),
                quality=dict(d.get("quality", {})),
                uncertainty=dict(d.get("uncertainty") or {}),
                **mats,
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"{source} is incomplete or damaged: {exc!r}") from None

    @classmethod
    def load(cls, path: str | Path) -> StereoCalibration:
        """Read a calibration JSON, with a message naming the file on any problem.

        Parameters
        ----------
        path : str or Path
            The JSON file (``bctscan calibrate -o``).

        Returns
        -------
        StereoCalibration
            The calibration.

        Raises
        ------
        InputError
            The file is missing, not JSON or not a valid calibration.
        """
        path = Path(path)
        d = read_json(path, what="calibration", fix="create one with 'bctscan calibrate'")
        return cls.from_dict(d, source=f"calibration {path}")

    def check_image_size(self, width: int, height: int) -> None:
        """Raise InputError if this calibration is for another image size.

        Parameters
        ----------
        width, height : int
            The images' size, px.

        Raises
        ------
        InputError
            The calibration was made at another size.
        """
        if (width, height) != tuple(self.image_size):
            raise InputError(
                f"calibration is for {self.image_size[0]}x{self.image_size[1]} images but these "
                f"are {width}x{height}; use the calibration taken with this camera setting"
            )
