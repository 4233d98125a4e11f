"""The notebook-sized API: ``from bctscan import reconstruct, calibrate, assess, Study``.

Thin front doors over :mod:`bctscan.recon` and :mod:`bctscan.calib` that take what a person
has at hand (file names, a glob, a capture folder, the board as the command line writes it)
and hand back the library's own records. ``bctscan/__init__.py`` loads this module on first
use, so ``import bctscan`` stays light.
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from bctscan._progress import Progress
from bctscan.errors import InputError

if TYPE_CHECKING:
    from bctscan.calib import CharucoSpec, StereoCalibration
    from bctscan.recon import Reconstruction, ReconstructionParams
    from bctscan.rig._capture_folder import CaptureFolder

PathLike = str | os.PathLike[str]


def reconstruct(
    left: PathLike | np.ndarray | CaptureFolder,
    right: PathLike | np.ndarray | None = None,
    calibration: PathLike | StereoCalibration | None = None,
    params: PathLike | ReconstructionParams | None = None,
    *,
    progress: Progress | None = None,
    cancel: Any = None,
    debug: bool = False,
) -> Reconstruction:
    """Reconstruct the torso surface from a stereo pair: files (or images) in, mesh out.

    Parameters
    ----------
    left : path, ndarray or capture folder
        The left image file (JPEG/PNG/TIFF, 8/16 bit, or camera RAW with ``bctscan[raw]``),
        the image itself (as :func:`bctscan.io.read_image` returns it), or a whole capture
        folder (its path, or the :class:`~bctscan.rig.CaptureFolder` that
        :meth:`bctscan.store.Study.capture_folder` returns), whose left and right images are
        used; ``right`` is then left out.
    right : path or ndarray, optional
        The right image, of the same kind as ``left``.
    calibration : path or StereoCalibration
        The stereo calibration (its JSON file, or the object :func:`calibrate` returns).
    params : path or ReconstructionParams, optional
        Reconstruction parameters (a JSON/YAML file or the model); the defaults otherwise.
    progress : callable ``(stage: str, fraction: float)``, optional
        Called before each stage and with ``("done", 1.0)``.
    cancel : object with ``is_set()``, optional
        Checked between stages (:class:`bctscan.errors.Cancelled` when set).
    debug : bool
        Keep each stage's image in ``Reconstruction.debug``.

    Returns
    -------
    Reconstruction
        ``vertices`` (V, 3) in mm in the left camera's frame, ``faces`` (F, 3), ``qa`` (the
        verdict and its reasons), ``timings``; ``save_ply(path)`` writes the mesh.

    Raises
    ------
    InputError
        A missing or unreadable input, images of different sizes, a calibration for another
        image size, or arguments that do not go together.
    ReconstructionError
        The pair cannot give a trustworthy surface (the message says why).

    See Also
    --------
    bctscan.recon.reconstruct : The same on images already in memory.
    """
    from bctscan.calib import StereoCalibration
    from bctscan.recon import ReconstructionParams, reconstruct_files
    from bctscan.recon import reconstruct as reconstruct_images

    if calibration is None:
        raise InputError("reconstruct needs the stereo calibration (calibration=...)")
    if right is None:
        folder = _capture_folder(left)
        left, right = folder.left_path, folder.right_path
    elif _is_folder(left):
        raise InputError("give either a capture folder alone, or a left and a right image")
    cal = (
        calibration
        if isinstance(calibration, StereoCalibration)
        else StereoCalibration.load(Path(calibration))
    )
    p = (
        params
        if params is None or isinstance(params, ReconstructionParams)
        else ReconstructionParams.load(Path(params))
    )
    if isinstance(left, np.ndarray) and isinstance(right, np.ndarray):
        return reconstruct_images(
            left, right, cal, params=p, progress=progress, cancel=cancel, debug=debug
        )
    if isinstance(left, np.ndarray) or isinstance(right, np.ndarray):
        raise InputError("give both images as files or both as arrays, not one of each")
    if _is_folder(left) or _is_folder(right):
        raise InputError("give either a capture folder alone, or a left and a right image")
    return reconstruct_files(
        Path(cast(PathLike, left)),
        Path(right),
        cal,
        params=p,
        progress=progress,
        cancel=cancel,
        debug=debug,
    )


def calibrate(
    left: PathLike | Sequence[PathLike],
    right: PathLike | Sequence[PathLike],
    board: str | CharucoSpec,
    square_mm: float | None = None,
    *,
    progress: Progress | None = None,
    **options: Any,
) -> StereoCalibration:
    """Calibrate the stereo rig from photographs of a chessboard or ChArUco board.

    Parameters
    ----------
    left, right : path, glob or sequence of paths
        The left and right cameras' photographs: a glob (``"calib/left_*.jpg"``) or the
        files themselves. Paired by natural name order (``left_01`` with ``right_01``).
    board : str or CharucoSpec
        ``"COLSxROWS"`` (a chessboard's INNER corners, e.g. ``"9x6"`` for 10x7 squares) or
        ``"charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT"``, as ``bctscan calibrate --board``.
    square_mm : float, optional
        A chessboard square's side in mm (sets the unit of every reconstruction); a ChArUco
        board carries its own sizes.
    progress : callable ``(stage: str, fraction: float)``, optional
        Called as images are searched and while solving.
    **options
        Passed on: ``model``, ``max_rms_px``, ``min_views``, ``alpha``, ``image_size``,
        ``workers`` (see :func:`bctscan.calib.calibrate_stereo`).

    Returns
    -------
    StereoCalibration
        The calibration; ``save(path)`` writes its JSON for ``bctscan reconstruct -c``.

    Raises
    ------
    CalibrationError
        Too few usable pairs or a poor fit; the message says what to re-shoot.
    InputError
        No files match, or the board description is invalid.
    """
    from bctscan.calib import CharucoSpec, calibrate_charuco, calibrate_stereo, parse_charuco

    lp, rp = _files(left, "left"), _files(right, "right")
    if isinstance(board, CharucoSpec) or board.strip().lower().startswith("charuco:"):
        spec = board if isinstance(board, CharucoSpec) else parse_charuco(board)
        if square_mm is not None and square_mm != spec.square_mm:
            raise InputError(
                f"square_mm={square_mm:g} contradicts the ChArUco board's {spec.square_mm:g} mm; "
                "leave it out (the board gives the sizes)"
            )
        return calibrate_charuco(lp, rp, spec, progress, **options)
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", board)
    if not m:
        raise InputError(f"board {board!r} is not COLSxROWS (inner corners, e.g. '9x6')")
    if square_mm is None:
        raise InputError("square_mm is missing: the chessboard square's side in mm")
    return calibrate_stereo(
        lp, rp, int(m.group(1)), int(m.group(2)), square_mm, progress, **options
    )


def _is_folder(x: object) -> bool:
    return hasattr(x, "left_path") or (isinstance(x, (str, os.PathLike)) and Path(x).is_dir())


def _capture_folder(x: object) -> CaptureFolder:
    from bctscan.rig._capture_folder import CaptureFolder

    if isinstance(x, CaptureFolder):
        return x
    if isinstance(x, (str, os.PathLike)) and Path(x).is_dir():
        return CaptureFolder(Path(x))
    raise InputError(
        f"{x!r} is not a capture folder; give a left and a right image (or a capture folder)"
    )


def _files(spec: PathLike | Sequence[PathLike], which: str) -> list[Path]:
    if isinstance(spec, (str, os.PathLike)):
        pattern = os.path.expanduser(os.fspath(spec))
        files = sorted(Path(p) for p in glob.glob(pattern) if os.path.isfile(p))
        if not files:
            raise InputError(f"{which}: {pattern!r} matches no files")
        return files
    return [Path(p) for p in spec]
