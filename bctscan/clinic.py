"""The clinic's use cases that join the study store with the pipeline.

A visit's result (reconstructed and stored when its capture has none yet) and the visit's
one-page report. The pipeline (``recon``, ``assess``, ``report``) never imports the store;
the command line (``bctscan report``) and the desktop app both call these, so the same visit
gives the same page either way.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bctscan._progress import Progress
from bctscan.errors import InputError

if TYPE_CHECKING:
    from bctscan.assess import FollowupResult, Landmarks, Measures
    from bctscan.calib import StereoCalibration
    from bctscan.store import Calibration, Capture, StoredReconstruction, Study, Visit


@dataclass
class VisitReport:
    """What :func:`visit_report` computed and wrote (mm, ml, %).

    Attributes
    ----------
    path : Path
        The PDF written.
    study_id : str
        The patient's study ID.
    visit_id : str
        The visit reported.
    reconstruction_id : str
        The stored result the page shows.
    reconstructed : bool
        True when the result was reconstructed (and stored) for this report.
    measures : Measures
        Volumes, distances, asymmetry and pBRA of the surface.
    followup : FollowupResult or None
        The change since the previous visit (None without one).
    previous_visit_id : str or None
        The visit compared with.
    landmarks_source : str
        ``"proposed"``, or ``"stored (placed by <operator>)"``.
    """

    path: Path
    study_id: str
    visit_id: str
    reconstruction_id: str
    reconstructed: bool
    measures: Measures = field(repr=False)
    followup: FollowupResult | None = field(repr=False, default=None)
    previous_visit_id: str | None = None
    landmarks_source: str = "proposed"

    def as_dict(self) -> dict[str, Any]:
        """What was written and measured, as a JSON-ready dict (``bctscan report --json``).

        Returns
        -------
        dict
            The report's path, the IDs, the measures and the change (None without one).
        """
        return {
            "report": str(self.path),
            "study_id": self.study_id,
            "visit": self.visit_id,
            "reconstruction": self.reconstruction_id,
            "reconstructed_now": self.reconstructed,
            "landmarks": self.landmarks_source,
            "measures": self.measures.as_dict(),
            "previous_visit": self.previous_visit_id,
            "change": None if self.followup is None else self.followup.as_dict(),
        }


def stored_mesh(study: Study, recon: StoredReconstruction) -> tuple[np.ndarray, np.ndarray]:
    """A stored result's surface.

    Parameters
    ----------
    study : Study
        Logged in.
    recon : StoredReconstruction
        The stored result.

    Returns
    -------
    vertices : (V, 3) float64 ndarray
        mm, left-camera frame.
    faces : (F, 3) int64 ndarray
        The triangles.

    Raises
    ------
    InputError
        The stored surface is not a triangle mesh.
    """
    import trimesh

    m = trimesh.load(
        io.BytesIO(study.mesh_bytes(recon)), file_type="ply", process=False, force="mesh"
    )
    if not isinstance(m, trimesh.Trimesh):
        raise InputError(f"the stored surface of reconstruction {recon.id} is not a triangle mesh")
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def ensure_result(
    study: Study,
    capture: Capture,
    *,
    calibration: str | Path | StereoCalibration | None = None,
    progress: Progress | None = None,
) -> tuple[StoredReconstruction, bool]:
    """The newest stored result of ``capture``; reconstructs and stores one when there is none.

    Parameters
    ----------
    study : Study
        Logged in.
    capture : Capture
        The stored capture.
    calibration : path or StereoCalibration, optional
        For a capture with no result yet (default: the one stored with the capture).
    progress : Progress, optional
        Passed to the reconstruction when one is needed.

    Returns
    -------
    (StoredReconstruction, bool)
        The stored result and whether it was made now.

    Raises
    ------
    InputError
        The capture has no result and no calibration (given or stored), or lacks an image.
    """
    from bctscan.calib import StereoCalibration
    from bctscan.recon import ReconstructionParams, reconstruct_files
    from bctscan.recon._result import ply_bytes

    recons = study.reconstructions(capture)
    if recons:
        return recons[-1], False
    if calibration is not None:
        cal = (
            calibration
            if isinstance(calibration, StereoCalibration)
            else StereoCalibration.load(calibration)
        )
        cal_rec: Calibration | str = study.add_calibration(calibration)
    elif capture.calibration_id:
        cal_rec = capture.calibration_id
        cal = study.load_calibration(cal_rec)
    else:
        raise InputError(
            f"capture {capture.id} has no result and no calibration was stored with it; "
            f"give one with --calibration FILE"
        )
    folder = study.capture_folder(capture)
    if folder.left_path is None or folder.right_path is None:
        raise InputError(f"capture {capture.id} lacks its left or right image")
    params = ReconstructionParams()
    r = reconstruct_files(
        folder.left_path, folder.right_path, cal, params=params, progress=progress
    )
    rec = study.add_reconstruction(
        capture,
        ply_bytes(r.vertices, r.faces, quality=r.confidence),
        params=params.model_dump(mode="json"),
        metrics={"points": r.n_points},
        qa=r.qa,
        timings=dict(r.timings),
        calibration=cal_rec,
    )
    return rec, True


def _landmarks(
    study: Study, visit: Visit, recon_id: str, v: np.ndarray, f: np.ndarray
) -> tuple[Landmarks, dict[str, Any] | None]:
    """The landmarks stored with the visit for this result, else the proposed ones."""
    from bctscan.assess import Landmarks, detect_landmarks

    stored = study.visit_landmarks(visit)
    if stored is not None and stored.get("reconstruction_id") in (None, recon_id):
        return Landmarks.from_dict(stored["landmarks"]), stored
    return detect_landmarks(v, f), None


def visit_report(
    study: Study,
    visit_id: str,
    output: str | Path,
    *,
    calibration: str | Path | StereoCalibration | None = None,
    treated: str | None = None,
    png: str | Path | None = None,
    progress: Progress | None = None,
) -> VisitReport:
    """Write a visit's one-page report PDF (and optionally PNG) from the study store.

    The page shows the visit's result (:meth:`bctscan.store.Study.visit_result`, what the
    app shows); a visit with captures but no result yet has its newest capture
    reconstructed and stored first. The measures use the landmarks stored with the visit
    when there are any, else the proposed ones; an earlier visit's surface, when the patient
    has one, gives the change.

    Parameters
    ----------
    study : Study
        Logged in.
    visit_id : str
        The visit's ID.
    output : str or Path
        The PDF file to write.
    calibration : path or StereoCalibration, optional
        For a capture with no result yet (default: the one stored with the capture).
    treated : {"left", "right"}, optional
        The treated side (pBRA and registration use the other).
    png : str or Path, optional
        Also write the page as PNG here.
    progress : Progress, optional
        Passed to the reconstruction when one is needed.

    Returns
    -------
    VisitReport
        What was computed and written.

    Raises
    ------
    InputError
        The visit has no capture, or a capture without a result has no calibration.
    """
    from bctscan.assess import followup, measure_torso
    from bctscan.io import read_image
    from bctscan.report import write_visit_report

    visit = study.visit(visit_id)
    patient = study.patient(visit.patient_id)
    captures = study.captures(visit)
    if not captures:
        raise InputError(f"visit {visit.id} has no capture; scan the patient first")
    # the result the app shows (a retake without a result leaves the earlier one in force);
    # with none yet, the newest capture is reconstructed and stored
    found = study.visit_result(visit)
    if found is not None:
        capture, recon = found
        made = False
    else:
        capture = captures[-1]
        recon, made = ensure_result(study, capture, calibration=calibration, progress=progress)
    v, f = stored_mesh(study, recon)
    lm, stored = _landmarks(study, visit, recon.id, v, f)
    source = "proposed" if stored is None else f"stored (placed by {stored.get('placed_by')})"
    meas = measure_torso(v, f, lm, treated=treated)
    fu, prev_visit = None, None
    prev = study.previous_surface(patient, visit)
    if prev is not None:
        prev_visit, prev_recon = prev
        pv, pf = stored_mesh(study, prev_recon)
        plm, _ = _landmarks(study, prev_visit, prev_recon.id, pv, pf)
        fu = followup(pv, pf, v, f, landmarks_previous=plm, landmarks_current=lm, treated=treated)
    folder = study.capture_folder(capture)
    img = read_image(folder.left_path) if folder.left_path is not None else None
    if img is not None:
        step = max(1, int(np.ceil(max(img.shape[:2]) / 900)))
        img = img[::step, ::step]
    path = write_visit_report(
        output,
        png=png,
        study_id=patient.study_id,
        visit_date=visit.date.isoformat(),
        visit_kind=visit.kind,
        operator=capture.operator,
        vertices=v,
        faces=f,
        measures=meas,
        front_image=img,
        followup=fu,
        previous_date=prev_visit.date.isoformat() if prev_visit is not None else None,
        meta={"visit": visit.id, "capture": capture.id, "result": recon.id, "landmarks": source},
    )
    return VisitReport(
        Path(path),
        patient.study_id,
        visit.id,
        recon.id,
        made,
        meas,
        fu,
        prev_visit.id if prev_visit is not None else None,
        source,
    )
