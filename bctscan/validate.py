"""Mannequin validation on the virtual rig: capture, calibrate, reconstruct, assess.

This is the product's main job without hardware (``bctscan demo``) and the engineer's
validation workflow: every number it prints is measured against the virtual rig's exact
ground truth, with the calibration *estimated* from rendered chessboards, never the true
camera parameters.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bctscan._json import jsonable
from bctscan._progress import Progress
from bctscan.errors import CalibrationError

if TYPE_CHECKING:
    from bctscan.assess import AccuracyReport
    from bctscan.calib import StereoCalibration
    from bctscan.recon import Reconstruction, ReconstructionParams
    from bctscan.sim import GroundTruth

log = logging.getLogger(__name__)

#: Schema of the validation summary (``summary-<run>.json``) this bctscan writes.
SUMMARY_SCHEMA_VERSION = 1


@dataclass
class ValidationResult:
    """What a validation run produced.

    Attributes
    ----------
    capture_dir : Path
        The virtual capture folder (images, rig profile, calibration views, ground truth).
    calibration_path, mesh_path : Path
    accuracy : AccuracyReport
        The mesh against ground truth (:class:`bctscan.assess.AccuracyReport`).
    plots : list of Path
    seconds : dict of str -> float
        Wall time of each step: capture, calibrate, reconstruct, assess, report.
    reconstruction : Reconstruction
        The :class:`bctscan.recon.Reconstruction`.
    """

    capture_dir: Path
    calibration_path: Path
    mesh_path: Path
    accuracy: AccuracyReport
    reconstruction: Reconstruction
    plots: list[Path] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """A JSON-serialisable summary (paths, step times, accuracy, QA).

        Returns
        -------
        dict
            ``capture``, ``calibration``, ``mesh``, ``plots`` (paths as str), ``seconds`` and
            ``reconstruction_stages_s`` (step times in s), ``accuracy`` and ``qa``.
        """
        return {
            "capture": str(self.capture_dir),
            "calibration": str(self.calibration_path),
            "mesh": str(self.mesh_path),
            "plots": [str(p) for p in self.plots],
            "seconds": self.seconds,
            "reconstruction_stages_s": dict(self.reconstruction.timings),
            "accuracy": self.accuracy.as_dict(),
            "qa": jsonable(self.reconstruction.qa, strict=False),
        }


def run_validation(
    out: str | Path,
    *,
    scene: str = "default",
    seed: int = 0,
    scale: float = 1.0,
    params: ReconstructionParams | None = None,
    progress: Progress | None = None,
) -> ValidationResult:
    """Run the whole mannequin validation on the virtual rig and write its outputs.

    Parameters
    ----------
    out : path
        Output folder, created if needed. A previous run's capture is reused only if it was
        rendered with the same scene, seed and scale; otherwise a new sub-folder is made.
    scene : str
        Named virtual-rig scene (``"default"``, ``"hard"``, ...).
    seed : int
    scale : float
        Image scale (1.0 = 3008x2000).
    params : ReconstructionParams, optional
    progress : callable(step: str, fraction: float), optional

    Returns
    -------
    ValidationResult
    """
    from bctscan import sim
    from bctscan.assess import check_surface
    from bctscan.calib import StereoCalibration
    from bctscan.io import read_image
    from bctscan.recon import reconstruct

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    def report(step: str, fraction: float) -> None:
        if progress is not None:
            progress(step, fraction)

    seconds: dict[str, float] = {}
    tag = f"{scene}-seed{seed}-x{scale:g}"

    t = time.perf_counter()
    capture_dir = out / f"capture-{tag}"
    if not (capture_dir / "capture.json").is_file():
        report("capture", 0.0)
        sim.simulate(scene, out=capture_dir, seed=seed, scale=scale)
    seconds["capture"] = time.perf_counter() - t
    report("capture", 1.0)

    t = time.perf_counter()
    calib_path = out / f"calibration-{tag}.json"
    if calib_path.is_file():
        calibration = StereoCalibration.load(calib_path)
    else:
        report("calibrate", 0.0)
        calibration = calibrate_capture(capture_dir)
        calibration.save(calib_path)
    seconds["calibrate"] = time.perf_counter() - t
    report("calibrate", 1.0)

    t = time.perf_counter()
    report("reconstruct", 0.0)
    left = read_image(capture_dir / _image_name(capture_dir, "left"))
    right = read_image(capture_dir / _image_name(capture_dir, "right"))
    recon = reconstruct(
        left,
        right,
        calibration,
        params=params,
        progress=lambda stage, frac: report(f"reconstruct:{stage}", frac),
    )
    mesh_path = out / f"mesh-{tag}.ply"
    recon.save_ply(mesh_path)
    seconds["reconstruct"] = time.perf_counter() - t
    report("reconstruct", 1.0)

    t = time.perf_counter()
    report("assess", 0.0)
    truth = sim.load_truth(capture_dir)
    accuracy = check_surface(recon.vertices, recon.faces, truth=truth, contour=False).accuracy
    seconds["assess"] = time.perf_counter() - t
    report("assess", 1.0)

    t = time.perf_counter()
    plots = _write_plots(
        out / f"plots-{tag}",
        recon,
        truth,
        accuracy,
        capture_dir,
        {"scene": scene, "seed": seed, "scale": scale, "mesh": str(mesh_path)},
    )
    seconds["report"] = time.perf_counter() - t

    result = ValidationResult(capture_dir, calib_path, mesh_path, accuracy, recon, plots, seconds)
    from bctscan.io import atomic_write_bytes

    doc = {"schema_version": SUMMARY_SCHEMA_VERSION, **result.summary()}
    atomic_write_bytes(out / f"summary-{tag}.json", json.dumps(doc, indent=2).encode())
    return result


def calibrate_capture(
    capture_dir: str | Path, *, progress: Progress | None = None
) -> StereoCalibration:
    """Calibrate from the chessboard views a (virtual) capture folder carries in ``calib/``.

    The one rule for a virtual capture's calibration: the validation run and the app's
    mannequin validation both estimate it this way (never the true camera parameters).

    Parameters
    ----------
    capture_dir : str or Path
        A capture folder with ``calib/board.json`` and ``calib/left_*`` / ``calib/right_*``
        views (as :func:`bctscan.sim.simulate` writes them).
    progress : Progress, optional
        Passed to :func:`bctscan.calib.calibrate_stereo`.

    Returns
    -------
    StereoCalibration
        Estimated from the views.

    Raises
    ------
    CalibrationError
        The folder has no ``calib/board.json`` or no views, or the views do not calibrate.
    """
    from bctscan.calib import calibrate_stereo

    calib = Path(capture_dir) / "calib"
    if not (calib / "board.json").is_file():
        raise CalibrationError(
            f"{capture_dir} has no calib/ chessboard views with a board.json; "
            "calibrate the rig from photographs of a board, or use a calibration file"
        )
    board = json.loads((calib / "board.json").read_text())
    return calibrate_stereo(
        sorted(calib.glob("left_*")),
        sorted(calib.glob("right_*")),
        int(board["cols"]),
        int(board["rows"]),
        float(board["square_mm"]),
        progress=progress,
    )


def _image_name(capture_dir: Path, role: str) -> str:
    meta = json.loads((capture_dir / "capture.json").read_text())
    return str(meta["frames"][role]["file"])


def _write_plots(
    folder: Path,
    recon: Reconstruction,
    truth: GroundTruth,
    accuracy: AccuracyReport,
    capture_dir: Path,
    meta: dict[str, Any],
) -> list[Path]:
    from bctscan.assess import capture_contours
    from bctscan.report import write_validation_plots

    contours, notes = capture_contours(recon.vertices, recon.faces, truth, capture_dir)
    for source, why in notes.items():
        log.warning("contour error (%s) not computed: %s", source, why)
    return write_validation_plots(
        folder, accuracy, contours, recon.vertices, recon.faces, meta=meta
    )
