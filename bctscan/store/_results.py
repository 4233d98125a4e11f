"""Study results: reconstructions under their result key, read back checked, earlier surfaces.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit); the
Accept of a scan, which stores a result with its capture, is ``_accept``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan._json import jsonable
from bctscan.errors import (
    InputError,
    StoreError,
)
from bctscan.rig._capture_folder import sha256_bytes
from bctscan.store._archive import Put, os_error, write_synced
from bctscan.store._captures import CapturesMixin
from bctscan.store._common import _id_of, _new_id
from bctscan.store._keys import result_key as _result_key
from bctscan.store._models import (
    CalibrationRow,
    CaptureRow,
    ReconstructionRow,
    utcnow,
)
from bctscan.store._patients import PatientsMixin
from bctscan.store._records import (
    Calibration,
    Capture,
    Operator,
    Patient,
    StoredReconstruction,
    Visit,
)

#: Version of an archived result's ``result.json`` (its own format: the store's database
#: schema migrates separately, and a newer database is refused on opening).
STORED_RESULT_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class _StagedResult:
    """A result written under a save's staging folder and placed, not yet recorded.

    Attributes
    ----------
    key : str
        The result key (its name in the archive).
    params, metrics, qa, timings : JSON values
        As stored in its row and ``result.json``.
    code_version : str
        The bctscan version that computed it.
    mesh_sha256, result_sha256 : str
        Checksums of ``mesh.ply`` and ``result.json``.
    mesh_size : int
        Bytes of ``mesh.ply``.
    """

    key: str
    params: Any
    code_version: str
    mesh_sha256: str
    mesh_size: int
    result_sha256: str
    metrics: Any
    qa: Any
    timings: Any


def _overwrite_refused(existing_id: str) -> StoreError:
    return StoreError(
        f"a result for these inputs, params and code version already exists "
        f"(reconstruction {existing_id}) with a different mesh; results are never "
        f"overwritten: change the params or code version"
    )


class ResultsMixin(PatientsMixin, CapturesMixin):
    """The reconstructions of a :class:`~bctscan.store.Study`."""

    # ------------------------------------------------------------------ results ------
    def result_key(
        self,
        capture: Capture | str,
        params: Any,
        code_version: str | None = None,
        calibration: Calibration | str | None = None,
    ) -> str:
        """Compute the key a result is stored under (:func:`bctscan.store.result_key`).

        SHA-256 of (capture and calibration checksums, params as canonical JSON, code
        version). Same inputs -> same key, here and in batch reprocessing.

        Parameters
        ----------
        capture : Capture or str
            The stored capture (or its id).
        params : dict or pydantic model
            Reconstruction parameters.
        code_version : str, optional
            Default: this bctscan's version.
        calibration : Calibration or str, optional
            The stored calibration (or its id) the result was computed with.

        Returns
        -------
        str
            The result key, 64 hex digits.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or the capture or calibration is not in the study.
        """
        from bctscan import __version__

        self._require("compute result keys")

        def fn(s: Session):
            c = self._get(s, CaptureRow, capture, "capture")
            cal = (
                self._get(s, CalibrationRow, calibration, "calibration").sha256
                if calibration is not None
                else None
            )
            return c.sha256, cal

        cap_sha, cal_sha = self._tx(fn, write=False)
        return self._key(cap_sha, cal_sha, params, code_version or __version__)

    @staticmethod
    def _key(cap_sha: str, cal_sha: str | None, params: Any, code_version: str) -> str:
        return _result_key(cap_sha, cal_sha, params, code_version)

    def find_reconstruction(self, key: str) -> StoredReconstruction | None:
        """Look up the stored result with this key (see :meth:`result_key`).

        Parameters
        ----------
        key : str
            A result key.

        Returns
        -------
        StoredReconstruction or None
            The result (trashed or not), or None when none has this key.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("look up reconstructions")
        row = self._tx(
            lambda s: s.scalar(select(ReconstructionRow).where(ReconstructionRow.key == key)),
            write=False,
        )
        return self._recon(row) if row else None

    def add_reconstruction(
        self,
        capture: Capture | str,
        mesh_ply: bytes,
        *,
        params: Any,
        metrics: dict | None = None,
        qa: dict | None = None,
        timings: dict | None = None,
        code_version: str | None = None,
        calibration: Calibration | str | None = None,
    ) -> StoredReconstruction:
        """Store a result (mesh PLY bytes + metrics + params) under its key.

        Reprocessing with other params or another code version gives a new key and a new
        record beside the old one. Storing the same key again returns the existing record
        when the mesh is identical and refuses (StoreError) when it differs: history is
        never overwritten. The mesh and a ``result.json`` go to the archive under
        ``results/<key>``; the record is audited as a 'create'.

        Parameters
        ----------
        capture : Capture or str
            The stored capture (or its id) the result was reconstructed from.
        mesh_ply : bytes
            The surface as PLY bytes (non-empty).
        params : dict or pydantic model
            Reconstruction parameters (part of the result key).
        metrics : dict, optional
            The result's metrics (such as point and triangle counts).
        qa : dict, optional
            The result's QA flags.
        timings : dict, optional
            Stage timings in seconds.
        code_version : str, optional
            Default: this bctscan's version (part of the result key).
        calibration : Calibration or str, optional
            The stored calibration (or its id) in force (part of the result key).

        Returns
        -------
        StoredReconstruction
            The new record, or the existing one when the same key already holds this mesh.

        Raises
        ------
        bctscan.errors.InputError
            ``mesh_ply`` is not non-empty bytes.
        bctscan.errors.StoreError
            Nobody is logged in or the operator may not create records; the capture or
            calibration is not in the study; the key already holds a different mesh; or the
            archive cannot be written (a full disk, say; nothing is recorded then).
        """
        from bctscan import __version__

        op = self._require("add reconstructions", "create")
        code_version = code_version or __version__
        if not isinstance(mesh_ply, (bytes, bytearray)) or not mesh_ply:
            raise InputError("mesh_ply must be the (non-empty) bytes of a PLY file")
        mesh_ply = bytes(mesh_ply)
        params_j, metrics_j, qa_j = jsonable(params), jsonable(metrics or {}), jsonable(qa or {})
        timings_j = jsonable(timings) if timings is not None else None

        def inputs(s: Session):
            c = self._get(s, CaptureRow, capture, "capture")
            cal = (
                self._get(s, CalibrationRow, calibration, "calibration")
                if calibration is not None
                else None
            )
            return c.id, c.sha256, (cal.id if cal else None), (cal.sha256 if cal else None)

        cap_id, cap_sha, cal_id, cal_sha = self._tx(inputs, write=False)
        key = self._key(cap_sha, cal_sha, params_j, code_version)
        mesh_sha = sha256_bytes(mesh_ply)
        existing = self.find_reconstruction(key)
        if existing is not None:
            if existing.mesh_sha256 == mesh_sha:
                return existing
            raise _overwrite_refused(existing.id)
        with self.archive.put("reconstruction") as put:
            put.is_referenced = self._is_referenced
            staged = self._stage_result(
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
            rec = self._tx(
                lambda s: self._recon(self._insert_reconstruction(s, staged, cap_id, cal_id, op))
            )
            put.done()
        return rec

    def _stage_result(
        self,
        put: Put,
        key: str,
        mesh_ply: bytes,
        *,
        inputs: dict[str, str | None],
        params: Any,
        code_version: str,
        metrics: Any,
        qa: Any,
        timings: Any,
    ) -> _StagedResult:
        """Write a result's ``mesh.ply`` and ``result.json`` under ``put`` and place them."""
        mesh_sha = sha256_bytes(mesh_ply)
        doc = {
            "schema_version": STORED_RESULT_SCHEMA_VERSION,
            "kind": "bctscan-reconstruction",
            "key": key,
            "inputs": inputs,
            "params": params,
            "code_version": code_version,
            "mesh": {"file": "mesh.ply", "sha256": mesh_sha, "bytes": len(mesh_ply)},
            "metrics": metrics,
            "qa": qa,
            "timings": timings,
            "created": utcnow().isoformat(),
        }
        result_json = json.dumps(doc, indent=2, sort_keys=True).encode()
        try:
            write_synced(put.stage / "result" / "mesh.ply", mesh_ply)
            write_synced(put.stage / "result" / "result.json", result_json)
        except OSError as exc:
            raise os_error(exc, "the reconstruction", self.archive.root) from None
        put.place(put.stage / "result", "results", key)
        return _StagedResult(
            key=key,
            params=params,
            code_version=code_version,
            mesh_sha256=mesh_sha,
            mesh_size=len(mesh_ply),
            result_sha256=sha256_bytes(result_json),
            metrics=metrics,
            qa=qa,
            timings=timings,
        )

    def _insert_reconstruction(
        self, s: Session, staged: _StagedResult, cap_id: str, cal_id: str | None, op: Operator
    ) -> ReconstructionRow:
        """Add the row of a staged (and placed) result; audited."""
        row = ReconstructionRow(
            id=_new_id(),
            capture_id=cap_id,
            calibration_id=cal_id,
            key=staged.key,
            params=staged.params,
            code_version=staged.code_version,
            mesh_sha256=staged.mesh_sha256,
            mesh_size=staged.mesh_size,
            result_sha256=staged.result_sha256,
            metrics=staged.metrics,
            qa=staged.qa,
            timings=staged.timings,
            created_at=utcnow(),
            created_by=op.id,
        )
        s.add(row)
        self._audit(s, "create", "reconstruction", row.id, capture=cap_id, key=staged.key)
        return row

    def previous_surface(
        self, patient: Patient | str, visit: Visit | str
    ) -> tuple[Visit, StoredReconstruction] | None:
        """The newest accepted surface from a visit of ``patient`` before ``visit``.

        Earlier means an earlier (date, creation time); among its captures the newest one with
        a result, and of that the newest result.

        Parameters
        ----------
        patient : Patient or str
            The patient (or their id).
        visit : Visit or str
            The current visit (itself never counts).

        Returns
        -------
        (Visit, StoredReconstruction) or None
            The earlier visit and its stored result (:meth:`mesh_bytes` reads the mesh); None
            when no earlier visit has one.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or ``visit`` is not in the study.
        """
        visits = self.visits(patient)
        current = (
            visit
            if isinstance(visit, Visit)
            else next((v for v in visits if v.id == _id_of(visit)), None)
        )
        if current is None:
            current = self.visit(_id_of(visit))
        earlier = [
            v
            for v in visits
            if v.id != current.id and (v.date, v.created_at) <= (current.date, current.created_at)
        ]
        for v in sorted(earlier, key=lambda v: (v.date, v.created_at), reverse=True):
            found = self.visit_result(v)
            if found is not None:
                return v, found[1]
        return None

    def visit_result(self, visit: Visit | str) -> tuple[Capture, StoredReconstruction] | None:
        """The result a visit stands for: its newest capture with a result, that one's newest.

        The app's result screen, the visit report and the follow-up of a later visit all use
        this one, so that they show the same surface (a retake the pipeline refused leaves the
        visit's earlier result in force).

        Parameters
        ----------
        visit : Visit or str
            The visit (or its id).

        Returns
        -------
        (Capture, StoredReconstruction) or None
            None when no capture of the visit has a result (results in the trash do not
            count).

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        for c in reversed(self.captures(visit)):
            recons = self.reconstructions(c)
            if recons:
                return c, recons[-1]
        return None

    def reconstruction(self, recon_id: str) -> StoredReconstruction:
        """Look up a stored result by id.

        Parameters
        ----------
        recon_id : str
            The reconstruction's id.

        Returns
        -------
        StoredReconstruction
            The record (trashed or not).

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or no reconstruction has this id.
        """
        self._require("look up reconstructions")
        return self._recon(
            self._tx(
                lambda s: self._get(s, ReconstructionRow, recon_id, "reconstruction"), write=False
            )
        )

    def reconstructions(
        self, capture: Capture | str, *, include_trashed: bool = False
    ) -> list[StoredReconstruction]:
        """List a capture's results, oldest first.

        Parameters
        ----------
        capture : Capture or str
            The stored capture (or its id).
        include_trashed : bool, default False
            Also list results in the trash.

        Returns
        -------
        list of StoredReconstruction
            The results, by creation time; empty for an unknown capture.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("list reconstructions")

        def fn(s: Session):
            q = (
                select(ReconstructionRow)
                .where(ReconstructionRow.capture_id == _id_of(capture))
                .order_by(ReconstructionRow.created_at)
            )
            if not include_trashed:
                q = q.where(ReconstructionRow.trashed_at.is_(None))
            return [self._recon(r) for r in s.scalars(q)]

        return self._tx(fn, write=False)

    def mesh_bytes(self, recon: StoredReconstruction | str) -> bytes:
        """Read a result's mesh, checked against its checksum; recorded as a 'view'.

        Parameters
        ----------
        recon : StoredReconstruction or str
            The stored result (or its id).

        Returns
        -------
        bytes
            The PLY bytes.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, the result is not in the study, or its mesh file is missing
            or does not match its checksum.
        """
        self._require("open reconstructions")
        rec = recon if isinstance(recon, StoredReconstruction) else self.reconstruction(recon)
        data = self._read_verified(rec.mesh_path, rec.mesh_sha256, f"reconstruction {rec.id}")
        self._tx(lambda s: self._audit(s, "view", "reconstruction", rec.id))
        return data
