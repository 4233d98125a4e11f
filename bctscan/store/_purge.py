"""Consent withdrawal: a patient deleted for good, leaving only an anonymous tombstone.

Unlike the trash (reversible, everything kept), :func:`purge_patient` deletes the patient's
rows (patient, identity, visits, captures and their file lists, reconstructions, the
export date shift) and the archive folders of those captures and results; calibrations are
shared records and stay. What remains is a ``purge_tombstone`` row holding a random id, the
date and the operator, and a ``purge`` audit event naming the tombstone.

Audit rows that mention the patient (by any of the deleted ids, the study ID or a content
address) are redacted, not deleted: their content is blanked, their content hash kept and
``redacted_by`` set to the tombstone, and the purge event lists them, so the audit chain
still verifies (:mod:`bctscan.store._audit`).

SQLite keeps deleted bytes in free pages and in the write-ahead log: the purge runs with
``secure_delete`` on, then ``VACUUM`` and a truncating WAL checkpoint, so no byte of the
patient is left in ``study.sqlite`` or its ``-wal`` file (unless another program holds a
read transaction open at that moment: the summary says so, and the next purge or
``bctscan store verify`` checkpoint finishes it). Folders are deleted after the database
commit; the tombstone lists them until they are gone, and a purge interrupted there is
finished by the next one.
"""

from __future__ import annotations

import json
import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sqlalchemy import delete, select, text, update
from sqlalchemy.orm import Session

from bctscan.errors import StoreError

if TYPE_CHECKING:
    from bctscan.store._base import StudyBase
    from bctscan.store._records import Patient


@dataclass(frozen=True)
class PurgeSummary:
    """What :func:`purge_patient` removed."""

    id: str  #: the tombstone's random id
    visits: int
    captures: int
    reconstructions: int
    folders: int  #: archive folders deleted
    audit_redacted: int  #: audit rows blanked (the chain still verifies)
    compacted: bool  #: the SQLite file was vacuumed and its WAL emptied


def purge_patient(study: StudyBase, patient: Patient | str, *, reason: str) -> PurgeSummary:
    """Delete ``patient`` for good (admin only, audited); see the module docstring.

    Parameters
    ----------
    study : Study
    patient : Patient or str
        The record, its id or its study ID.
    reason : str
        Why (e.g. ``"consent withdrawn"``); kept in the audit log, so it must not identify
        the patient.

    Returns
    -------
    PurgeSummary
        What was deleted, and whether the database file was compacted.

    Raises
    ------
    StoreError
        Not an admin, unknown patient.
    """
    from bctscan.store._models import (
        AuditRow,
        CaptureFileRow,
        CaptureRow,
        DeidSecretRow,
        IdentityRow,
        LandmarkRow,
        LandmarkSetRow,
        PatientRow,
        PurgeTombstoneRow,
        ReconstructionRow,
        VisitRow,
        utcnow,
    )

    op = study._require("purge patients")
    if op.role != "admin":
        raise StoreError(f"operator {op.username} ({op.role}) may not purge patients; ask an admin")
    if not reason or not reason.strip():
        raise StoreError("give the reason for the purge (e.g. 'consent withdrawn')")
    finish_pending(study)
    tomb_id = uuid.uuid4().hex
    ref = patient if isinstance(patient, str) else patient.id
    sqlite = study._engine.dialect.name == "sqlite"

    def fn(s: Session):
        if sqlite:
            s.execute(text("PRAGMA secure_delete = ON"))
        p = s.scalar(
            select(PatientRow)
            .where((PatientRow.id == ref) | (PatientRow.study_id == ref))
            .with_for_update()
        )
        if p is None:
            raise StoreError(f"cannot purge: patient {ref} is not in study {study.location}")
        vids = list(s.scalars(select(VisitRow.id).where(VisitRow.patient_id == p.id)))
        caps = list(
            s.execute(select(CaptureRow.id, CaptureRow.sha256).where(CaptureRow.visit_id.in_(vids)))
        )
        cids = [c.id for c in caps]
        recs = list(
            s.execute(
                select(
                    ReconstructionRow.id,
                    ReconstructionRow.key,
                    ReconstructionRow.mesh_sha256,
                    ReconstructionRow.result_sha256,
                ).where(ReconstructionRow.capture_id.in_(cids))
            )
        )
        file_shas = list(
            s.scalars(select(CaptureFileRow.sha256).where(CaptureFileRow.capture_id.in_(cids)))
        )
        needles = {p.id, p.study_id, *vids, *cids, *(c.sha256 for c in caps), *file_shas}
        for r in recs:
            needles |= {r.id, r.key, r.mesh_sha256, r.result_sha256}
        redacted = []
        for a in s.scalars(select(AuditRow).where(AuditRow.redacted_by.is_(None))):
            blob = json.dumps([a.entity_id, a.detail], default=str)
            if any(n in blob for n in needles):
                a.entity_id, a.detail, a.redacted_by = None, {"redacted": True}, tomb_id
                redacted.append(a.id)
        rids = [r.id for r in recs]
        s.execute(delete(LandmarkRow).where(LandmarkRow.visit_id.in_(vids)))
        s.execute(delete(LandmarkSetRow).where(LandmarkSetRow.visit_id.in_(vids)))
        s.execute(  # another visit's set placed on one of these surfaces keeps its points
            update(LandmarkSetRow)
            .where(LandmarkSetRow.reconstruction_id.in_(rids))
            .values(reconstruction_id=None)
        )
        s.execute(delete(ReconstructionRow).where(ReconstructionRow.capture_id.in_(cids)))
        s.execute(delete(CaptureFileRow).where(CaptureFileRow.capture_id.in_(cids)))
        s.execute(delete(CaptureRow).where(CaptureRow.id.in_(cids)))
        s.execute(delete(VisitRow).where(VisitRow.id.in_(vids)))
        s.execute(delete(IdentityRow).where(IdentityRow.patient_id == p.id))
        s.execute(delete(DeidSecretRow).where(DeidSecretRow.scope == p.id))
        s.execute(delete(PatientRow).where(PatientRow.id == p.id))
        pending = [["captures", c.sha256] for c in caps] + [["results", r.key] for r in recs]
        s.add(
            PurgeTombstoneRow(
                id=tomb_id, purged_at=utcnow(), operator=op.username, pending=pending or None
            )
        )
        study._audit(
            s,
            "purge",
            "tombstone",
            tomb_id,
            tombstone=tomb_id,
            redacted=redacted,
            reason=reason.strip(),
            visits=len(vids),
            captures=len(cids),
            reconstructions=len(recs),
        )
        return len(vids), len(cids), len(recs), len(redacted)

    n_visits, n_caps, n_recs, n_red = study._tx(fn)
    folders = finish_pending(study)
    return PurgeSummary(tomb_id, n_visits, n_caps, n_recs, folders, n_red, compact(study))


def finish_pending(study: StudyBase) -> int:
    """Delete the archive folders that committed purges still list.

    Parameters
    ----------
    study : Study
        The open study.

    Returns
    -------
    int
        How many folders were deleted.

    Raises
    ------
    StoreError
        If a folder cannot be deleted (the database part of the purge stays done).
    """
    from bctscan.rig._capture_folder import _fsync_dir
    from bctscan.store._archive import _rmtree
    from bctscan.store._models import PurgeTombstoneRow

    rows = study._tx(
        lambda s: [
            (t.id, list(t.pending or []))
            for t in s.scalars(
                select(PurgeTombstoneRow).where(PurgeTombstoneRow.pending.is_not(None))
            )
        ],
        write=False,
    )
    done = 0
    for tid, pending in rows:
        for kind, name in pending:
            if study._is_referenced(kind, name):
                continue  # the same content was saved again since (another record owns it now)
            folder = study.archive.path(kind, name)
            if folder.exists():
                _rmtree(folder)
                if folder.exists():
                    raise StoreError(
                        f"cannot delete {folder} of a purged patient; check its permissions "
                        f"and purge again (the database part is done)"
                    )
                _fsync_dir(folder.parent)
                done += 1

        def clear(s, tid=tid):
            s.execute(
                text("PRAGMA secure_delete = ON")
            ) if study._engine.dialect.name == "sqlite" else None
            s.get(PurgeTombstoneRow, tid).pending = None

        study._tx(clear)
    return done


def compact(study: StudyBase) -> bool:
    """SQLite: VACUUM and truncate the WAL, so deleted bytes leave the files.

    Parameters
    ----------
    study : Study
        The open study.

    Returns
    -------
    bool
        True if both completed (another reader may hold the WAL; then False); always True
        for PostgreSQL.
    """
    if study._engine.dialect.name != "sqlite":
        return True
    study._engine.dispose()  # our pooled connections would pin the WAL
    raw = study._engine.raw_connection()
    try:
        con = raw.driver_connection
        assert con is not None  # a connection just opened
        con.execute("PRAGMA secure_delete = ON")
        con.execute("VACUUM")
        busy = con.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()[0]
    finally:
        raw.close()
    return busy == 0
