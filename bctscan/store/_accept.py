"""The Accept of a scan: calibration, capture, result and landmarks stored as one.

Part of :class:`bctscan.store.Study` (a mixin on the captures and results it stores): the
files are written and placed first, then every row is recorded in one transaction.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan._json import jsonable
from bctscan.errors import (
    InputError,
    StoreError,
)
from bctscan.rig._capture_folder import (
    CAPTURE_META,
    sha256_bytes,
    sha256_file,
)
from bctscan.store._calibrations import _calibration_bytes
from bctscan.store._captures import _StagedCapture
from bctscan.store._common import _id_of
from bctscan.store._landmarks import landmark_record, write_landmarks
from bctscan.store._models import (
    CalibrationRow,
    CaptureRow,
    PatientRow,
    ReconstructionRow,
    VisitRow,
)
from bctscan.store._records import (
    Calibration,
    Capture,
    SavedScan,
    Visit,
)
from bctscan.store._results import ResultsMixin, _overwrite_refused

if TYPE_CHECKING:
    from bctscan.calib._format import StereoCalibration


def _check_capture_in_visit(row: CaptureRow, visit_id: str) -> None:
    """Refuse to save again a stored capture that belongs to another visit or is in the trash."""
    if row.visit_id != visit_id:
        raise StoreError(
            f"this capture is already in the study as capture {row.id} of "
            f"another visit; it was not saved again"
        )
    if row.trashed_at is not None:
        raise StoreError(
            f"this capture is in the trash as capture {row.id}; restore it "
            f"instead of saving it again"
        )


class AcceptMixin(ResultsMixin):
    """The Accept of a scan in a :class:`~bctscan.store.Study`."""

    def save_scan(
        self,
        visit: Visit | str,
        folder: str | os.PathLike,
        mesh_ply: bytes,
        *,
        params: Any,
        calibration: Calibration | StereoCalibration | str | os.PathLike | None = None,
        capture_qa: dict | None = None,
        metrics: dict | None = None,
        qa: dict | None = None,
        timings: dict | None = None,
        code_version: str | None = None,
        landmarks: dict | None = None,
    ) -> SavedScan:
        """Accept a scan: archive its calibration, capture folder and reconstruction.

        The files are written first (each checked, fsynced and renamed into the archive),
        then everything is recorded in one database transaction: a failure at any point
        leaves the study as it was (files already placed that no row references go to
        ``lost+found`` and are never part of the study), and the same call simply repeated
        completes the save.

        Each part that is already stored is reused, so calling it again with the same
        arguments after a failure (a full disk while writing the mesh, say) returns the same
        records as a first success would; a scan saved twice is stored once.

        Parameters
        ----------
        visit : Visit or str
            The visit the capture belongs to.
        folder : path
            The capture folder (``capture.json``, images, ``rig.json``); copied and checked.
        mesh_ply : bytes
            The accepted surface as PLY bytes.
        params : dict or pydantic model
            StoredReconstruction parameters (part of the result key).
        calibration : Calibration, StereoCalibration or path, optional
            The calibration in force (a stored record, a calibration, or its JSON file).
        capture_qa : dict, optional
            QA flags of the capture.
        metrics, qa, timings : dict, optional
            The reconstruction's metrics, QA flags and stage timings (seconds).
        code_version : str, optional
            Default: this bctscan's version.
        landmarks : dict, optional
            :meth:`bctscan.assess.Landmarks.as_dict` of this surface: saved as the visit's
            landmarks (placed by the operator logged in) in the same transaction.

        Returns
        -------
        SavedScan
            The stored capture, calibration (None without one) and reconstruction.

        Raises
        ------
        bctscan.errors.InputError
            ``mesh_ply`` is not non-empty bytes, the calibration file is not a calibration,
            or ``landmarks`` is not a landmark dict.
        bctscan.errors.StoreError
            Nobody is logged in or the operator may not create records; disk full (nothing
            is recorded; save again); damaged capture folder; a capture already saved for
            another visit or in the trash; a different mesh already stored for these inputs.
        """
        from bctscan import __version__

        op = self._require("save scans", "create")
        if not isinstance(mesh_ply, (bytes, bytearray)) or not mesh_ply:
            raise InputError("mesh_ply must be the (non-empty) bytes of a PLY file")
        mesh_ply = bytes(mesh_ply)
        code_version = code_version or __version__
        params_j, metrics_j, qa_j = jsonable(params), jsonable(metrics or {}), jsonable(qa or {})
        timings_j = jsonable(timings) if timings is not None else None
        cap_qa = jsonable(capture_qa or {})
        visit_id = _id_of(visit)
        src = Path(folder)
        cal_rec: Calibration | None = None  # stored already
        cal_new: tuple[StereoCalibration, bytes, str] | None = None  # perhaps not yet
        if isinstance(calibration, Calibration):
            cal_rec = calibration
        elif calibration is not None:
            cal_obj, cal_data = _calibration_bytes(calibration)
            cal_new = (cal_obj, cal_data, sha256_bytes(cal_data))
        cal_sha = cal_rec.sha256 if cal_rec else cal_new[2] if cal_new else None
        mark = landmark_record(landmarks, op.username, None) if landmarks is not None else None
        mesh_sha = sha256_bytes(mesh_ply)

        def visit_open(s: Session) -> None:
            v = self._get(s, VisitRow, visit_id, "visit")
            p = self._get(s, PatientRow, v.patient_id, "patient")
            if v.trashed_at is not None or p.trashed_at is not None:
                raise StoreError(f"visit {v.id} (or its patient) is in the trash; restore it first")

        self._tx(visit_open, write=False)
        cap = self._capture_in_visit(src, visit_id)  # stored by an earlier Accept
        with self.archive.put("scan") as put:
            put.is_referenced = self._is_referenced
            staged_cap: _StagedCapture | None = None
            if cap is None:
                staged_cap = self._stage_capture(put, folder=src)
                cap_sha = staged_cap.sha256
            else:
                cap_sha = cap.sha256
            key = self._key(cap_sha, cal_sha, params_j, code_version)
            existing = self.find_reconstruction(key)
            if existing is not None and existing.mesh_sha256 != mesh_sha:
                raise _overwrite_refused(existing.id)
            if staged_cap is not None:
                put.place(staged_cap.folder, "captures", cap_sha)
            if cal_new is not None and not self._is_referenced("calibrations", cal_new[2]):
                self._stage_calibration(put, cal_new[1], cal_new[2])
            staged_res = None
            if existing is None:
                staged_res = self._stage_result(
                    put,
                    key,
                    mesh_ply,
                    inputs={"capture_sha256": cap_sha, "calibration_sha256": cal_sha},
                    params=params_j,
                    code_version=code_version,
                    metrics=metrics_j,
                    qa=qa_j,
                    timings=timings_j,
                )

            def record(s: Session) -> SavedScan:
                visit_open(s)
                cal_row = None
                if cal_rec is not None:
                    cal_row = self._get(s, CalibrationRow, cal_rec, "calibration")
                elif cal_new is not None:
                    cal_row = self._calibration_row(s, cal_new[2], cal_new[0], None, op)
                cap_row = s.scalar(select(CaptureRow).where(CaptureRow.sha256 == cap_sha))
                if cap_row is None:
                    if staged_cap is None:
                        raise StoreError(
                            f"capture {cap_sha[:12]} left the study while it was being saved; "
                            f"save again"
                        )
                    cal_id = cal_row.id if cal_row is not None else None
                    cap_row = self._insert_capture(s, staged_cap, visit_id, cal_id, cap_qa, op)
                else:
                    _check_capture_in_visit(cap_row, visit_id)
                rec_row = s.scalar(select(ReconstructionRow).where(ReconstructionRow.key == key))
                if rec_row is None:
                    if staged_res is None:
                        raise StoreError(
                            f"result {key[:12]} left the study while it was being saved; save again"
                        )
                    cal_id = cal_row.id if cal_row is not None else None
                    rec_row = self._insert_reconstruction(s, staged_res, cap_row.id, cal_id, op)
                elif rec_row.mesh_sha256 != mesh_sha:
                    raise _overwrite_refused(rec_row.id)
                if mark is not None:
                    write_landmarks(
                        self, s, visit_id, {**mark, "reconstruction_id": rec_row.id}, op.id
                    )
                return SavedScan(
                    self._capture(s, cap_row),
                    self._calibration(cal_row) if cal_row is not None else None,
                    self._recon(rec_row),
                )

            # a second Accept of the same scan racing this one: the loser's commit violates
            # a unique key, and its retry finds (and returns) the winner's rows
            saved = self._tx(record, retry_integrity=True)
            put.done()
        return saved

    def accept_result(
        self,
        visit: Visit | str,
        folder: str | os.PathLike,
        mesh_ply: bytes,
        result: Any,
        *,
        calibration: Calibration | StereoCalibration | str | os.PathLike | None = None,
        capture_qa: dict | None = None,
        metrics: dict | None = None,
        landmarks: dict | None = None,
    ) -> SavedScan:
        """The nurse's Accept: store a capture and its reconstruction in one transaction.

        :meth:`save_scan` with the params, QA flags and stage timings taken from the
        reconstruction itself, so every caller stores the same fields the same way: either
        all of it is stored (calibration, capture, result, landmarks) or none of it, and
        pressing Accept again after a failure completes the save.

        Parameters
        ----------
        visit : Visit or str
            The visit the capture belongs to.
        folder : path
            The capture folder.
        mesh_ply : bytes
            The accepted surface as PLY bytes (:func:`bctscan.recon.ply_bytes`).
        result : bctscan.recon.Reconstruction
            Read for ``params``, ``timings``, ``qa``, and ``vertices``/``faces`` (counted when
            ``metrics`` is not given).
        calibration : Calibration, StereoCalibration or path, optional
            The calibration in force (a stored record, a calibration, or its JSON file).
        capture_qa : dict, optional
            The capture checks (:meth:`bctscan.recon.CaptureQA.as_dict`).
        metrics : dict, optional
            Default: ``{"points": V, "triangles": F}``. NaN values are stored as null.
        landmarks : dict, optional
            :meth:`bctscan.assess.Landmarks.as_dict` placed on this surface, saved with it.

        Returns
        -------
        SavedScan
            Accepting the same scan again (after a full disk, say) completes what is missing
            and returns the same records.

        Raises
        ------
        bctscan.errors.InputError
            As :meth:`save_scan`.
        bctscan.errors.StoreError
            As :meth:`save_scan`.
        """
        params = getattr(result, "params", None)
        if metrics is None:
            metrics = {"points": int(len(result.vertices)), "triangles": int(len(result.faces))}
        return self.save_scan(
            visit,
            Path(folder),
            mesh_ply,
            params=params if params is not None else {},
            calibration=calibration or None,
            capture_qa=capture_qa,
            metrics=metrics,
            timings=dict(getattr(result, "timings", {}) or {}),
            qa=dict(getattr(result, "qa", {}) or {}),
            landmarks=landmarks,
        )

    def _capture_in_visit(self, folder: Path, visit_id: str) -> Capture | None:
        """Find the stored capture with the same ``capture.json`` as ``folder``.

        Returns it if it belongs to ``visit_id`` (StoreError if it belongs elsewhere or is in
        the trash), else None.
        """
        try:
            sha = sha256_file(folder / CAPTURE_META)
        except OSError:
            return None  # add_capture says what is wrong with the folder

        def fn(s: Session):
            row = s.scalar(select(CaptureRow).where(CaptureRow.sha256 == sha))
            if row is None:
                return None
            _check_capture_in_visit(row, visit_id)
            return self._capture(s, row)

        return self._tx(fn, write=False)
