"""The torso landmarks of one mesh as a record, and their JSON file.

Names, the body frame, per-landmark confidence and source (proposed or placed by hand),
which proposed ones are unsure, and the landmark file ``bctscan measure --landmarks`` reads.
How they are proposed from a mesh is :mod:`bctscan.assess._landmarks`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._compare import Plane
from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes

#: Landmark names, in the order they are reported.
LANDMARK_NAMES = ("sternal_notch", "nipple_left", "nipple_right", "imf_left", "imf_right")

#: Camera frame (OpenCV, patient facing the cameras): up is -y, anterior is -z.
CAMERA_FRAME = ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0))
#: A y-up frame with the subject facing +z (MakeHuman, exports with ``--y-up``).
Y_UP_FRAME = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

_SCHEMA = 1

#: A proposed landmark with a confidence below this was not seen as a feature of the scan
#: (a fold hidden under the breast, no nipple bump, no notch dip): its point is an estimate
#: that a user should check or place by hand before distances to it are used.
UNSURE_BELOW = 0.5

#: Why a proposed landmark is unsure, by kind (see :attr:`Landmarks.unsure`).
_UNSURE_REASON = {
    "imf": (
        "the fold is hidden under the breast (or faint) in this scan; its lowest point is"
        " estimated between the breast and the chest wall the cameras see below it"
    ),
    "nipple": (
        "no nipple stands out on this breast (no nipple bump, two bumps alike, or two gaps"
        " in the scan that could each be the lost areola); the point is an estimate"
    ),
    "sternal_notch": "no sternal notch dip is found on the midline; the top of the midline is used",
}


def not_seen_phrase(unsure: Iterable[str], words: dict[str, str]) -> str:
    """How a page or a panel says which proposed landmarks the scan did not show.

    Parameters
    ----------
    unsure : iterable of str
        Landmark names (:attr:`Landmarks.unsure`'s keys), in the order to name them.
    words : dict
        Name -> the words for it ("left fold (IMF)", "her left fold").

    Returns
    -------
    str
        E.g. ``"left fold (IMF), right fold (IMF) not seen in this scan (hidden under the
        breast)"``; the reason in brackets only when every one is a fold.
    """
    names = list(unsure)
    hidden = bool(names) and all(k.startswith("imf_") for k in names)
    said = ", ".join(words.get(k, k) for k in names)
    return f"{said} not seen in this scan" + (" (hidden under the breast)" if hidden else "")


@dataclass(frozen=True)
class Landmarks:
    """Torso landmarks of one mesh, in the mesh's frame (mm).

    Attributes
    ----------
    points : dict of str -> (3,) float
        ``sternal_notch``, ``nipple_left``, ``nipple_right``, ``imf_left``, ``imf_right``
        (lowest point of each inframammary fold). ``left``/``right`` are the patient's.
    confidence : dict of str -> float
        0 to 1 per landmark and for ``midline`` (see the module docstring).
    midline : Plane
        The midline (mid-sagittal) plane; its normal points to the patient's left.
    up, anterior : (3,) float
        Unit vectors of the body frame in the mesh's frame.
    source : dict of str -> str
        ``"auto"`` or ``"manual"`` per landmark and for ``midline``.
    """

    points: dict[str, np.ndarray]
    confidence: dict[str, float]
    midline: Plane
    up: np.ndarray
    anterior: np.ndarray
    source: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.points[name]

    @property
    def unsure(self) -> dict[str, str]:
        """The proposed landmarks whose feature the scan did not show, and why.

        Returns
        -------
        dict of str -> str
            Landmark name to a one-line reason, for every ``"auto"`` landmark whose confidence
            is below :data:`UNSURE_BELOW` (manual ones are never unsure).
        """
        out = {}
        for name in self.points:
            if self.source.get(name, "auto") == "manual":
                continue
            if self.confidence.get(name, 1.0) < UNSURE_BELOW:
                out[name] = _UNSURE_REASON[name.split("_")[0] if name != "sternal_notch" else name]
        return out

    @property
    def left_axis(self) -> np.ndarray:
        """Unit vector to the patient's left (the midline normal).

        Returns
        -------
        (3,) float ndarray
            In the mesh's frame.
        """
        return self.midline.normal

    @property
    def up_axis(self) -> np.ndarray:
        """``up`` made orthogonal to the midline normal (unit).

        Returns
        -------
        (3,) float ndarray
            In the mesh's frame.
        """
        n = self.midline.normal
        u = self.up - (self.up @ n) * n
        return cast(np.ndarray, u / np.linalg.norm(u))

    @property
    def anterior_axis(self) -> np.ndarray:
        """Unit anterior vector orthogonal to the midline normal and :attr:`up_axis`.

        Returns
        -------
        (3,) float ndarray
            In the mesh's frame.
        """
        return np.cross(self.midline.normal, self.up_axis)

    def body(self, pts: ArrayLike) -> np.ndarray:
        """Mesh-frame points in body coordinates (left of the midline, up, anterior), mm.

        The origin is on the midline plane at its ``point``.

        Parameters
        ----------
        pts : (N, 3) array_like, mm
            Points in the mesh's frame.

        Returns
        -------
        (N, 3) float64 ndarray, mm
            The points in body coordinates.
        """
        m = np.stack([self.left_axis, self.up_axis, self.anterior_axis])
        return cast(np.ndarray, (np.asarray(pts, dtype=np.float64) - self.midline.point) @ m.T)

    def as_dict(self) -> dict[str, Any]:
        """The landmarks as a JSON-ready dict (the format :meth:`save` writes).

        Returns
        -------
        dict
            Schema, units, frame, each landmark (position mm, confidence, source), midline.
        """
        return {
            "schema": _SCHEMA,
            "units": "mm",
            "frame": {"up": self.up.tolist(), "anterior": self.anterior.tolist()},
            "landmarks": {
                k: {
                    "position_mm": np.asarray(v, float).tolist(),
                    "confidence": float(self.confidence.get(k, 1.0)),
                    "source": self.source.get(k, "auto"),
                }
                for k, v in self.points.items()
            },
            "midline": {
                "point_mm": self.midline.point.tolist(),
                "normal": self.midline.normal.tolist(),
                "confidence": float(self.confidence.get("midline", 1.0)),
                "source": self.source.get("midline", "auto"),
            },
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> Landmarks:
        """The inverse of :meth:`as_dict` (every landmark and the midline needed).

        Parameters
        ----------
        doc : dict
            As :meth:`as_dict` returns it.

        Returns
        -------
        Landmarks
            The landmarks.

        Raises
        ------
        InputError
            When a landmark or the midline is missing or malformed.
        """
        try:
            lm = doc["landmarks"]
            pts = {
                k: np.asarray(lm[k]["position_mm"], dtype=np.float64).reshape(3)
                for k in LANDMARK_NAMES
            }
            conf = {k: float(lm[k].get("confidence", 1.0)) for k in LANDMARK_NAMES}
            src = {k: str(lm[k].get("source", "auto")) for k in LANDMARK_NAMES}
            m = doc["midline"]
            plane = Plane.make(m["point_mm"], m["normal"])
            conf["midline"], src["midline"] = (
                float(m.get("confidence", 1.0)),
                str(m.get("source", "auto")),
            )
            fr = doc.get("frame", {})
            up = np.asarray(fr.get("up", CAMERA_FRAME[0]), dtype=np.float64)
            ant = np.asarray(fr.get("anterior", CAMERA_FRAME[1]), dtype=np.float64)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"landmark record is incomplete or malformed ({exc})") from None
        return cls(pts, conf, plane, up, ant, src)

    def save(self, path: str | Path) -> Path:
        """Write the landmarks as JSON (atomic).

        Parameters
        ----------
        path : str or Path
            The file to write.

        Returns
        -------
        Path
            The file written.
        """
        path = Path(path)
        atomic_write_bytes(path, (json.dumps(self.as_dict(), indent=2) + "\n").encode())
        return path

    def with_overrides(self, other: dict[str, Any]) -> Landmarks:
        """A copy with some landmarks (and/or the midline) replaced, marked ``manual``.

        Parameters
        ----------
        other : dict
            Landmark names to (3,) positions (mm), and optionally ``"midline"`` to a
            :class:`Plane`.

        Returns
        -------
        Landmarks
            The copy; the landmarks not in ``other`` are unchanged.
        """
        pts, conf, src = dict(self.points), dict(self.confidence), dict(self.source)
        plane = self.midline
        for k, v in other.items():
            if k == "midline":
                plane = v if v.normal @ self.midline.normal >= 0 else Plane(v.point, -v.normal)
            else:
                pts[k] = np.asarray(v, dtype=np.float64).reshape(3)
            conf[k], src[k] = 1.0, "manual"
        return Landmarks(pts, conf, plane, self.up, self.anterior, src)


def read_landmark_file(path: str | Path) -> dict[str, Any]:
    """Read a landmarks JSON file (a complete record or overrides).

    The format :meth:`Landmarks.save` writes, or a plain object ``{"nipple_left": [x, y, z],
    ...}`` (mm, the mesh's frame); any subset of the names, and optionally ``"midline":
    {"point_mm": [...], "normal": [...]}``.

    Parameters
    ----------
    path : str or Path
        The JSON file.

    Returns
    -------
    dict of name -> (3,) array, and ``"midline"`` -> Plane when given.

    Raises
    ------
    InputError
        A missing or malformed file, or an unknown landmark name (the message names it).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"landmarks file {path} does not exist")
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"landmarks file {path} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"landmarks file {path} must hold a JSON object of name -> [x, y, z]")
    items = (
        dict(doc.get("landmarks", {}))
        if "landmarks" in doc
        else {k: v for k, v in doc.items() if k not in ("schema", "units", "frame", "midline")}
    )
    out: dict[str, Any] = {}
    for k, v in items.items():
        if k not in LANDMARK_NAMES:
            raise InputError(
                f"landmarks file {path}: unknown landmark {k!r}; use {', '.join(LANDMARK_NAMES)}"
            )
        pos = v.get("position_mm") if isinstance(v, dict) else v
        try:
            arr = np.asarray(pos, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise InputError(
                f"landmarks file {path}: {k} must be [x, y, z] in mm, got {pos!r}"
            ) from None
        if not np.isfinite(arr).all():
            raise InputError(f"landmarks file {path}: {k} has a non-finite coordinate")
        out[k] = arr
    if "midline" in doc:
        m = doc["midline"]
        try:
            out["midline"] = Plane.make(m["point_mm"], m["normal"])
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"landmarks file {path}: midline needs point_mm [x, y, z] and normal [x, y, z]"
            ) from None
    return out


def load_landmarks(path: str | Path) -> Landmarks:
    """Read a complete landmarks file written by :meth:`Landmarks.save`.

    Parameters
    ----------
    path : str or Path
        The JSON file.

    Returns
    -------
    Landmarks
        Every landmark and the midline, with their confidences and sources.

    Raises
    ------
    InputError
        When the file is missing, malformed or lacks a landmark or the midline.
    """
    d = read_landmark_file(path)
    doc = json.loads(Path(path).read_text())
    missing = [n for n in LANDMARK_NAMES if n not in d] + ([] if "midline" in d else ["midline"])
    if missing:
        raise InputError(
            f"landmarks file {path} lacks {', '.join(missing)}; it is only usable as overrides"
        )
    fr = doc.get("frame", {})
    up = np.asarray(fr.get("up", CAMERA_FRAME[0]), float)
    ant = np.asarray(fr.get("anterior", CAMERA_FRAME[1]), float)
    lm = doc.get("landmarks", {})
    conf = {
        k: float(lm.get(k, {}).get("confidence", 1.0)) if isinstance(lm.get(k), dict) else 1.0
        for k in LANDMARK_NAMES
    }
    src = {
        k: lm.get(k, {}).get("source", "manual") if isinstance(lm.get(k), dict) else "manual"
        for k in LANDMARK_NAMES
    }
    conf["midline"] = float(doc["midline"].get("confidence", 1.0))
    src["midline"] = doc["midline"].get("source", "manual")
    return Landmarks({k: d[k] for k in LANDMARK_NAMES}, conf, d["midline"], up, ant, src)


# -- detection ------------------------------------------------------------------------------
