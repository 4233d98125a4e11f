"""Ground truth of a virtual capture: the true mesh and per-pixel geometry, LEFT camera frame, mm.

Files (inside the capture folder):

``truth/truth.npz``
    ``vertices (V,3) float64``, ``faces (F,3) int32``, ``face_roi (F,) bool``,
    ``face_part (F,) int8`` (0 torso or plane, 1 left arm, 2 right arm),
    ``visible (H,W) bool`` (left pixels whose surface point both cameras see, unoccluded and
    facing them, and the projector lights), ``points (H,W,3) float32`` (true 3D point of the
    left pixel centre's ray, NaN where it misses the subject), ``K1 D1 K2 D2 R T``
    (``x_right = R x_left + T``), ``side_K side_D side_R side_T`` (``x_side = side_R x_left +
    side_T``), ``image_size`` (width, height), ``landmark_names``/``landmarks`` (mm).
``truth/mesh.ply``
    The same mesh as binary PLY.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bctscan.errors import InputError

TRUTH_NPZ = "truth/truth.npz"
TRUTH_PLY = "truth/mesh.ply"


@dataclass
class GroundTruth:
    """The true scene of a virtual capture (see module docstring for the fields)."""

    vertices: np.ndarray
    faces: np.ndarray
    face_roi: np.ndarray
    visible: np.ndarray
    points: np.ndarray
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    side_K: np.ndarray
    side_R: np.ndarray
    side_T: np.ndarray
    side_D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    landmarks: dict = field(default_factory=dict)
    face_part: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.face_part is None:  # truth written before arms existed: all torso
            self.face_part = np.zeros(len(self.faces), dtype=np.int8)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the left image, px.

        Returns
        -------
        (int, int)
            Width, height.
        """
        return int(self.visible.shape[1]), int(self.visible.shape[0])

    @property
    def baseline_mm(self) -> float:
        """The distance between the stereo cameras' centres, mm.

        Returns
        -------
        float
            ``|T|``.
        """
        return float(np.linalg.norm(self.T))

    def trimesh(self):
        """The true surface as a trimesh mesh (the whole scene's truth: torso and arms).

        Returns
        -------
        trimesh.Trimesh
            Vertices and faces as stored (not processed).
        """
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def roi_mesh(self):
        """The breast-ROI part of the true mesh (trimesh).

        Returns
        -------
        trimesh.Trimesh
            The breast-region faces only (vertices unchanged).
        """
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces[self.face_roi], process=False)

    def arrays(self) -> dict[str, np.ndarray]:
        """The truth as named arrays (what ``truth/truth.npz`` holds).

        Returns
        -------
        dict of str to ndarray
            Mesh, visibility, cameras and landmarks.
        """
        names = list(self.landmarks)
        return {
            "vertices": np.asarray(self.vertices, np.float64),
            "faces": np.asarray(self.faces, np.int32),
            "face_roi": np.asarray(self.face_roi, bool),
            "face_part": np.asarray(self.face_part, np.int8),
            "visible": np.asarray(self.visible, bool),
            "points": np.asarray(self.points, np.float32),
            "K1": self.K1,
            "D1": self.D1,
            "K2": self.K2,
            "D2": self.D2,
            "R": self.R,
            "T": self.T,
            "side_K": self.side_K,
            "side_D": self.side_D,
            "side_R": self.side_R,
            "side_T": self.side_T,
            "image_size": np.array(self.image_size, dtype=np.int64),
            "landmark_names": np.array(names, dtype="U32"),
            "landmarks": np.array([self.landmarks[n] for n in names], dtype=np.float64).reshape(
                -1, 3
            ),
        }


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A compressed ``.npz`` with fixed member timestamps: the same arrays give the same bytes.

    Parameters
    ----------
    arrays : dict of str to ndarray
        The members, by name.

    Returns
    -------
    bytes
        The ``.npz`` file.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(arr), allow_pickle=False)
            zf.writestr(
                info, member.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=1
            )
    return buf.getvalue()


def ply_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary little-endian PLY of a triangle mesh (float64 vertices, int32 faces).

    Parameters
    ----------
    vertices : (V, 3) float ndarray
        Vertex positions, mm.
    faces : (F, 3) int ndarray
        Triangles.

    Returns
    -------
    bytes
        The whole file.
    """
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.ascontiguousarray(faces, dtype="<i4")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment bctscan virtual rig ground truth, mm, left camera frame\n"
        f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    rec = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = f
    return header + v.tobytes() + rec.tobytes()


def load_truth(capture_dir: str | Path) -> GroundTruth:
    """Read the ground truth of a virtual capture folder.

    Parameters
    ----------
    capture_dir : str or Path
        The capture folder (``bctscan sim -o``).

    Returns
    -------
    GroundTruth
        The true mesh, visibility, cameras and landmarks.

    Raises
    ------
    InputError
        If the folder has no ``truth/truth.npz`` (not a virtual capture) or it is damaged.
    """
    path = Path(capture_dir) / TRUTH_NPZ
    if not path.is_file():
        raise InputError(
            f"{capture_dir} has no ground truth ({TRUTH_NPZ} missing); "
            "only virtual captures have one"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise InputError(f"ground truth {path} is damaged: {exc}") from None
    names = [str(n) for n in d.pop("landmark_names", [])]
    lms = d.pop("landmarks", np.zeros((0, 3)))
    d.pop("image_size", None)
    return GroundTruth(landmarks=dict(zip(names, lms)), **d)
