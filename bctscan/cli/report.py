"""``bctscan report``: the one-page visit report (PDF) of a visit in the study store.

When the visit has a capture but no stored result yet, the capture is reconstructed first and
the result stored with it (under its key: reprocessing never overwrites history). The
measures use the landmarks stored with the visit when there are any, else the proposed ones;
an earlier visit's surface, when the patient has one, gives the change since then.
"""

from __future__ import annotations

import argparse
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bctscan.errors import InputError

if TYPE_CHECKING:
    from bctscan.assess._followup import FollowupResult
    from bctscan.assess._measures import Measures


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan report`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "report",
        help="one-page visit report (PDF): photograph, surface with landmarks, measures, change",
        description="Write the clinic's one-page report of a visit: study ID, date, operator, the "
        "front photograph, the surface from the front and the side with its landmarks, breast "
        "volumes with their repeatability, distances, asymmetry, pBRA and the change since "
        "the patient's previous scan. Reconstructs and stores the visit's result first when "
        "it has a capture but no result.",
    )
    p.add_argument(
        "--store",
        help="study folder or database URL (default: $BCTSCAN_STORE or the user data folder)",
    )
    p.add_argument("--archive", help="archive folder (PostgreSQL studies)")
    p.add_argument(
        "--user",
        default=os.environ.get("BCTSCAN_USER"),
        help="operator to log in as (default: $BCTSCAN_USER); password from $BCTSCAN_PASSWORD or"
        " a prompt",
    )
    p.add_argument(
        "--visit", required=True, metavar="ID", help="the visit's ID ('bctscan store list')"
    )
    p.add_argument(
        "--calibration",
        "-c",
        metavar="FILE",
        help="stereo calibration JSON for a capture that has no result yet (default: the "
        "calibration stored with the capture)",
    )
    p.add_argument(
        "--treated",
        choices=["left", "right"],
        help="treated side (pBRA and registration use the other)",
    )
    p.add_argument("-o", "--output", required=True, help="PDF file to write")
    p.add_argument("--png", metavar="FILE", help="also write the page as PNG")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (IDs, measures, change)"
    )
    p.set_defaults(func=run)


@dataclass
class VisitReport:
    """What :func:`visit_report` computed and wrote (mm, ml, %)."""

    path: Path
    study_id: str
    visit_id: str
    reconstruction_id: str
    reconstructed: bool
    measures: Measures = field(repr=False)
    followup: FollowupResult | None = field(repr=False, default=None)
    previous_visit_id: str | None = None
    landmarks_source: str = "proposed"

    def as_dict(self) -> dict:
        """What was written and measured, as a JSON-ready dict (``--json``).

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


def _mesh(study, recon) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m = trimesh.load(
        io.BytesIO(study.mesh_bytes(recon)), file_type="ply", process=False, force="mesh"
    )
    if not isinstance(m, trimesh.Trimesh):
        raise InputError(f"the stored surface of reconstruction {recon.id} is not a triangle mesh")
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def ensure_result(study, capture, *, calibration=None, progress=None):
    """The newest stored result of ``capture``; reconstructs and stores one when there is none.

    Parameters
    ----------
    study : Study
        Logged in.
    capture : Capture
        The stored capture.
    calibration : path or StereoCalibration, optional
        For a capture with no result yet (default: the one stored with the capture).
    progress : callable(stage, fraction), optional
        Passed to the reconstruction when one is needed.

    Returns
    -------
    (Reconstruction, bool)
        The stored result and whether it was made now.
    """
    from bctscan.calib import StereoCalibration
    from bctscan.recon import ReconstructionParams, reconstruct_files
    from bctscan.recon._result import ply_bytes

    recons = study.reconstructions(capture)
    if recons:
        return recons[-1], False
    if calibration is not None:
        cal = (
            StereoCalibration.load(calibration)
            if not isinstance(calibration, StereoCalibration)
            else calibration
        )
        cal_rec = study.add_calibration(
            calibration if not isinstance(calibration, StereoCalibration) else cal
        )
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


def visit_report(
    study,
    visit_id: str,
    output,
    *,
    calibration=None,
    treated: str | None = None,
    png=None,
    progress=None,
) -> VisitReport:
    """Write a visit's one-page report PDF (and optionally PNG) from the study store.

    Parameters
    ----------
    study : Study
        Logged in.
    visit_id : str
        The visit's ID.
    output : path (.pdf)
        The PDF file to write.
    calibration : path or StereoCalibration, optional
        For a capture with no result yet (default: the one stored with the capture).
    treated : {"left", "right"}, optional
        The treated side (pBRA and registration use the other).
    png : path, optional
        Also write the page as PNG here.
    progress : callable(stage, fraction), optional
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
    from bctscan.assess import detect_landmarks, followup, measure_torso
    from bctscan.assess._landmarks import Landmarks
    from bctscan.io import read_image
    from bctscan.report import write_visit_report
    from bctscan.store._landmarks import visit_landmarks

    visit = study.visit(visit_id)
    patient = study.patient(visit.patient_id)
    captures = study.captures(visit)
    if not captures:
        raise InputError(f"visit {visit.id} has no capture; scan the patient first")
    capture = captures[-1]
    recon, made = ensure_result(study, capture, calibration=calibration, progress=progress)
    v, f = _mesh(study, recon)
    stored = visit_landmarks(study, visit)
    source = "proposed"
    if stored is not None and stored.get("reconstruction_id") in (None, recon.id):
        lm = Landmarks.from_dict(stored["landmarks"])
        source = f"stored (placed by {stored.get('placed_by')})"
    else:
        lm = detect_landmarks(v, f)
    meas = measure_torso(v, f, lm, treated=treated)
    fu, prev_visit = None, None
    prev = study.previous_surface(patient, visit)
    if prev is not None:
        prev_visit, prev_recon = prev
        pv, pf = _mesh(study, prev_recon)
        prev_stored = visit_landmarks(study, prev_visit)
        if prev_stored is not None and prev_stored.get("reconstruction_id") in (
            None,
            prev_recon.id,
        ):
            plm = Landmarks.from_dict(prev_stored["landmarks"])
        else:
            plm = detect_landmarks(pv, pf)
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


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan report`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.cli.store import _session

    out = Path(args.output)
    if out.suffix.lower() != ".pdf":
        raise InputError(f"output {out} must end in .pdf")
    if args.png and Path(args.png).suffix.lower() != ".png":
        raise InputError(f"--png {args.png} must end in .png")
    if args.calibration and not Path(args.calibration).is_file():
        raise InputError(f"calibration {args.calibration} does not exist")
    study = _session(args)
    try:
        rep = visit_report(
            study, args.visit, out, calibration=args.calibration, treated=args.treated, png=args.png
        )
    finally:
        study.close()
    if args.json:
        print(json.dumps(rep.as_dict()))
    else:
        m = rep.measures
        print(f"visit report for {rep.study_id}, visit {rep.visit_id}: {rep.path}")
        if rep.reconstructed:
            print(f"  reconstructed the capture and stored the result {rep.reconstruction_id}")
        print(
            f"  breast volume right {m.volume_ml['right']:.0f} ml,"
            f" left {m.volume_ml['left']:.0f} ml; "
            f"pBRA {m.pbra:.1f} %; landmarks {rep.landmarks_source}"
        )
        if rep.followup is not None:
            for s in ("right", "left"):
                c = rep.followup.sides[s]
                verdict = (
                    "within measurement error"
                    if c.volume_within_error
                    else f"{c.volume_change_ml:+.0f} ml"
                )
                print(f"  change since visit {rep.previous_visit_id}, {s}: {verdict}")
        if args.png:
            print(f"  page as PNG: {args.png}")
    return 0
