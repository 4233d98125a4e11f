"""Offline reprocessing jobs: find inputs, key results, run one job.

A result is stored under ``OUT/<capture name>/<key>/`` where ``key`` is derived from the
input files' checksums, the reconstruction parameters and the code version, so reprocessing
with new parameters or a new release adds a result beside the old ones and never
overwrites history. Each surface gets the app's check (:func:`bctscan.assess.check_surface`:
accuracy against a virtual capture's truth, the side-view contour error where it can be had),
saved in ``result.json``.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bctscan import __version__
from bctscan._json import read_json
from bctscan._models import check_schema_version
from bctscan.errors import BctscanError, InputError
from bctscan.io import atomic_write_bytes
from bctscan.rig._capture_folder import CAPTURE_META, CaptureFolder

log = logging.getLogger(__name__)

#: Schema of a batch result's ``result.json`` this bctscan writes, and the newest it reads.
RESULT_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Job:
    """One image pair to reconstruct.

    Attributes
    ----------
    name : str
        Capture name (folder name), used for the output folder.
    left, right : str
        Image paths.
    calibration : str
        Calibration JSON path.
    params : str or None
        Parameters file (JSON/YAML), or None for defaults.
    capture : str or None
        The capture folder (holding ``capture.json``); None: the folder of ``left``.
    """

    name: str
    left: str
    right: str
    calibration: str
    params: str | None = None
    capture: str | None = None


@dataclass(frozen=True)
class JobResult:
    """What one job gave.

    Attributes
    ----------
    name : str
        The job's capture name.
    ok : bool
        True if a result is there (made now or reused).
    key : str
        The result key (64 hex digits; ``""`` when it could not be computed).
    output : str
        The result folder ``OUT/<name>/<key>/`` (``""`` without a key).
    seconds : float
        Wall time of the job in s (0 for a reused result).
    points : int
        Vertices of the mesh.
    message : str
        Why the job failed (``""`` when it did not).
    skipped : bool
        True if a complete result with the same key was reused.
    note : str
        The surface check's numbers in words and why a part of it is missing (``""``: none),
        as the app shows them.
    """

    name: str
    ok: bool
    key: str
    output: str
    seconds: float
    points: int = 0
    message: str = ""
    skipped: bool = False
    note: str = ""


def find_jobs(
    root: str | Path, calibration: str | Path, params: str | Path | None = None
) -> list[Job]:
    """Every capture folder (a folder holding ``capture.json``) under ``root``, sorted by path.

    Parameters
    ----------
    root : str or Path
        The folder searched, recursively.
    calibration : str or Path
        Calibration JSON used by every job.
    params : str or Path, optional
        Parameters file (JSON/YAML) used by every job; None for defaults.

    Returns
    -------
    list of Job
        One job per capture folder with both images.

    Raises
    ------
    InputError
        If ``root`` does not exist or holds no capture folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"batch input {root} is not a folder")
    jobs = []
    for meta in sorted(root.rglob(CAPTURE_META)):
        cap = CaptureFolder(meta.parent)
        if cap.left_path is None or cap.right_path is None:
            continue
        jobs.append(
            Job(
                meta.parent.name,
                str(cap.left_path),
                str(cap.right_path),
                str(calibration),
                str(params) if params else None,
                str(meta.parent),
            )
        )
    if not jobs:
        raise InputError(f"no capture folders (with {CAPTURE_META}) under {root}")
    return jobs


def result_key(job: Job) -> str:
    """Key of a job's result: the study store's :func:`~bctscan.store.result_key_for_files`.

    Parameters
    ----------
    job : Job

    Returns
    -------
    str
        64 hex digits; the key :meth:`bctscan.store.Study.result_key` gives the same capture,
        calibration file and parameters in a study.

    Raises
    ------
    InputError
        If the capture's ``capture.json``, the calibration or the parameters file cannot be read.
    """
    from bctscan.recon import ReconstructionParams
    from bctscan.store import result_key_for_files

    params = ReconstructionParams.load(job.params) if job.params else ReconstructionParams()
    capture = job.capture if job.capture is not None else str(Path(job.left).parent)
    return result_key_for_files(capture, job.calibration, params, __version__)


def run_job(job: Job, out_root: str) -> JobResult:
    """Reconstruct one job into ``out_root/<name>/<key>/``; never raises for a bad input.

    An existing complete result with the same key is reused (``skipped=True``).

    Parameters
    ----------
    job : Job
        What to reconstruct.
    out_root : str
        The output root; the result goes to ``out_root/<name>/<key>/`` (``mesh.ply``, then
        ``result.json``).

    Returns
    -------
    JobResult
        ``ok=False`` with the message for a bad input or a failed reconstruction.
    """
    from bctscan.recon import reconstruct_files

    t0 = time.perf_counter()
    try:
        key = result_key(job)
    except BctscanError as exc:
        return JobResult(job.name, False, "", "", time.perf_counter() - t0, message=str(exc))
    folder = Path(out_root) / job.name / key
    done = folder / "result.json"
    if done.is_file():
        try:
            info = read_result(done)
        except InputError as exc:
            return JobResult(job.name, False, key, str(folder), 0.0, message=str(exc))
        return JobResult(
            job.name,
            True,
            key,
            str(folder),
            0.0,
            info.get("points", 0),
            skipped=True,
            note=_note(info.get("check") or {}),
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
        recon = reconstruct_files(job.left, job.right, job.calibration, params=job.params)
        check = check_capture_surface(recon.vertices, recon.faces, job.capture or job.left)
        recon.save_ply(folder / "mesh.ply")
        info = {
            "schema_version": RESULT_SCHEMA_VERSION,
            "job": asdict(job),
            "key": key,
            "bctscan_version": __version__,
            "points": int(len(recon.vertices)),
            "triangles": int(len(recon.faces)),
            "timings_s": dict(recon.timings),
            "params": recon.params.model_dump(mode="json"),
            "check": check,
        }
        # result.json is written last: its presence marks a complete result
        atomic_write_bytes(done, json.dumps(info, indent=2, default=str).encode())
        return JobResult(
            job.name,
            True,
            key,
            str(folder),
            time.perf_counter() - t0,
            len(recon.vertices),
            note=_note(check),
        )
    except BctscanError as exc:
        return JobResult(
            job.name, False, key, str(folder), time.perf_counter() - t0, message=str(exc)
        )


def read_result(path: str | Path) -> dict[str, Any]:
    """Read a batch result's ``result.json``.

    Parameters
    ----------
    path : str or Path
        The file (``OUT/<name>/<key>/result.json``).

    Returns
    -------
    dict
        What :func:`run_job` wrote: ``job``, ``key``, ``points``, ``timings_s``, ``params``,
        ``check`` (the surface check; missing in results of schema 1 written before it was
        saved), ...

    Raises
    ------
    InputError
        The file cannot be read, is not a JSON object, or was written by a newer bctscan
        (a newer ``schema_version``).
    """
    path = Path(path)
    info = read_json(path, what="batch result", fix="delete its folder to reprocess the capture")
    if not isinstance(info, dict):
        raise InputError(f"batch result {path} is not a JSON object; delete its folder")
    check_schema_version(info, RESULT_SCHEMA_VERSION, what=f"batch result {path}")
    return info


def check_capture_surface(
    vertices: np.ndarray, faces: np.ndarray, capture: str | Path
) -> dict[str, Any]:
    """The app's surface check of a reprocessed capture (its Reprocess screen's).

    :func:`bctscan.assess.check_surface` with what the capture folder holds: a virtual
    capture's true surface (accuracy, and the contour error against it), else its side
    photograph (no contour error without a calibrated side camera: the check says so).

    Parameters
    ----------
    vertices : (V, 3) float ndarray
        The surface, mm, left-camera frame.
    faces : (F, 3) int ndarray
        Its triangles.
    capture : str or Path
        The capture folder, or a file in it.

    Returns
    -------
    dict
        JSON-ready: ``metrics`` (the check's numbers by part), ``summary`` (them in words) and
        ``note`` (why a part is missing; ``""`` when none is).

    Raises
    ------
    BctscanError
        When the surface cannot be checked (the same refusal the app shows). A true surface
        that cannot be read is logged and left out, as the app does.
    """
    from bctscan._json import jsonable
    from bctscan.assess import check_surface

    folder = Path(capture)
    if not folder.is_dir():
        folder = folder.parent
    truth = None
    if (folder / "truth" / "truth.npz").is_file():
        from bctscan.sim import load_truth

        try:
            truth = load_truth(folder)
        except BctscanError:  # as in the app: the truth is a bonus, it never blocks a result
            log.exception("could not read the ground truth of %s", folder)
    side = next(iter(sorted(folder.glob("side.*"))), None)  # not used when there is a truth
    found = check_surface(vertices, faces, truth=truth, side_image=side)
    return {
        "metrics": jsonable(found.metrics, strict=False),
        "summary": found.summary.strip(),
        "note": found.note,
    }


def _note(check: dict[str, Any]) -> str:
    return " ".join(str(check.get(k) or "") for k in ("summary", "note")).strip()
