"""Export a study (or some patients) as one zip (:mod:`bctscan.store._exchange`).

De-identified (the default) follows DICOM PS3.15 Annex E, Basic profile with modified
dates (:mod:`bctscan.store._export_deid`); the manifest's ``deidentification`` section lists
what was removed and changed. ``identified=True`` writes everything as stored (admins only,
audited): the clinic's own copies. :mod:`bctscan.store._import` reads the zip back
elsewhere with the same IDs.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan.errors import StoreError
from bctscan.rig._capture_folder import sha256_bytes
from bctscan.store._archive import os_error
from bctscan.store._exchange import (
    FORMAT,
    FORMAT_VERSION,
    ExportSummary,
    ImportSummary,
    _read_checked,
    _row_dict,
)
from bctscan.store._export_deid import _deidentified_files, _deidentify_rows
from bctscan.store._models import (
    AuditRow,
    CalibrationRow,
    CaptureFileRow,
    CaptureRow,
    OperatorRow,
    PatientRow,
    ReconstructionRow,
    VisitRow,
    utcnow,
)

if TYPE_CHECKING:
    from bctscan.store._study import Study


def export_study(
    study: Study,
    dest: Path,
    *,
    patients=None,
    identified: bool = False,
    include_trashed: bool = False,
    include_notes: bool = False,
) -> ExportSummary:
    """Write the export zip (see the module docstring); de-identified unless ``identified``.

    Parameters
    ----------
    study : Study
    dest : Path
        The ``.zip`` to write (replaced atomically, never left half-written).
    patients : iterable of Patient or id/study ID, optional
        Default: every patient.
    identified : bool
        Everything as stored, identity included (admins only; for the clinic's own backups).
    include_trashed : bool
    include_notes : bool
        De-identified exports drop free-text visit notes unless this is True.

    Returns
    -------
    ExportSummary
        The zip written and what it holds.
    """
    op = study._require("export", "export")
    if identified:
        study._require("export identifying fields", "export-identified")
    dest = Path(dest)
    if dest.suffix.lower() != ".zip":
        raise StoreError(f"export file {dest} must end in .zip")
    wanted = None if patients is None else [p if isinstance(p, str) else p.id for p in patients]

    def gather(s: Session):
        usernames = {r.id: r.username for r in s.scalars(select(OperatorRow))}
        q = select(PatientRow)
        if wanted is not None:
            q = q.where(PatientRow.id.in_(wanted) | PatientRow.study_id.in_(wanted))
        pats = list(s.scalars(q))
        if wanted is not None and len(pats) < len(set(wanted)):
            found = {p.id for p in pats} | {p.study_id for p in pats}
            missing = [w for w in wanted if w not in found]
            raise StoreError(f"cannot export: patient {missing[0]} is not in the study")
        if not include_trashed:
            pats = [p for p in pats if p.trashed_at is None]
        pids = [p.id for p in pats]
        visits = [
            v
            for v in s.scalars(select(VisitRow).where(VisitRow.patient_id.in_(pids)))
            if include_trashed or v.trashed_at is None
        ]
        vids = [v.id for v in visits]
        caps = [
            c
            for c in s.scalars(select(CaptureRow).where(CaptureRow.visit_id.in_(vids)))
            if include_trashed or c.trashed_at is None
        ]
        cids = [c.id for c in caps]
        cfiles = list(s.scalars(select(CaptureFileRow).where(CaptureFileRow.capture_id.in_(cids))))
        recs = [
            r
            for r in s.scalars(
                select(ReconstructionRow).where(ReconstructionRow.capture_id.in_(cids))
            )
            if include_trashed or r.trashed_at is None
        ]
        cal_ids = {c.calibration_id for c in caps} | {r.calibration_id for r in recs}
        cal_q = (
            select(CalibrationRow)
            if wanted is None
            else select(CalibrationRow).where(CalibrationRow.id.in_(cal_ids))
        )
        cals = list(s.scalars(cal_q))
        owner = {p: p for p in pids}
        owner.update({v.id: v.patient_id for v in visits})
        owner.update({c.id: owner[c.visit_id] for c in caps})
        owner.update({r.id: owner[r.capture_id] for r in recs})
        ids = set(pids) | set(vids) | set(cids) | {r.id for r in recs} | {c.id for c in cals}
        audit = [a for a in s.scalars(select(AuditRow).where(AuditRow.entity_id.in_(ids)))]
        doc = {
            "operators": [
                {"username": r.username, "role": r.role} for r in s.scalars(select(OperatorRow))
            ],
            "patients": [_row_dict(p, usernames) for p in pats],
            # filled below, unsealed, so a study with another identity key can import them
            "identities": [],
            "visits": [_row_dict(v, usernames) for v in visits],
            "calibrations": [_row_dict(c, usernames) for c in cals],
            "captures": [_row_dict(c, usernames) for c in caps],
            "capture_files": [_row_dict(f, usernames) for f in cfiles],
            "reconstructions": [_row_dict(r, usernames) for r in recs],
            "audit": [_row_dict(a, usernames) for a in audit],
        }
        return doc, pids, owner

    doc, pids, owner = study._tx(gather, write=False)
    deid = None
    if identified:
        doc["identities"] = study.identities_for_export(pids)
        files = _identified_files(study, doc)
        exported_by = op.username
    else:
        from bctscan.store._deid import Deidentifier, load_secrets

        deid = Deidentifier(*study._tx(lambda s: load_secrets(s, pids), retry_integrity=True))
        _deidentify_rows(deid, doc, owner, include_notes=include_notes)
        files = _deidentified_files(study, deid, doc, owner)
        exported_by = deid.pseudonym("op", op.username)
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "study_uuid": study.uuid,
        "exported_at": utcnow().isoformat() if identified else None,
        "exported_by": exported_by,
        "identified": bool(identified),
        **doc,
    }
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".partial", dir=dest.parent)
        os.close(fd)
    except OSError as exc:
        raise os_error(exc, "the export", dest.parent) from None
    try:
        sums, listed = [], {}
        with zipfile.ZipFile(tmp, "w") as zf:

            def put(zp: str, data: bytes) -> str:
                info = (
                    zipfile.ZipInfo(zp, date_time=(1980, 1, 1, 0, 0, 0))
                    if deid
                    else zipfile.ZipInfo(zp, date_time=_dt.datetime.now().timetuple()[:6])
                )
                info.compress_type = (
                    zipfile.ZIP_STORED
                    if zp.lower().endswith((".jpg", ".jpeg"))
                    else zipfile.ZIP_DEFLATED
                )
                info.external_attr = 0o644 << 16
                zf.writestr(info, data)
                sha = sha256_bytes(data)
                sums.append(f"{sha}  {zp}")
                return sha

            for zp, data in files:
                listed[zp] = put(zp, data)
            manifest["files"] = listed
            if deid is not None:
                manifest["deidentification"] = deid.report(include_notes=include_notes)
            put("manifest.json", json.dumps(manifest, indent=1, sort_keys=True).encode())
            put("checksums.sha256", ("\n".join(sums) + "\n").encode())
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
    except OSError as exc:
        raise os_error(exc, "the export", dest) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)

    def audit(s: Session):
        for pid in pids:
            study._audit(
                s,
                "export",
                "patient",
                pid,
                file=dest.name,
                identified=bool(identified),
                notes=bool(identified or include_notes),
            )

    study._tx(audit)
    return ExportSummary(
        dest,
        bool(identified),
        len(doc["patients"]),
        len(doc["visits"]),
        len(doc["captures"]),
        len(doc["reconstructions"]),
        len(listed),
    )


def _identified_files(study: Study, doc: dict) -> Iterator[tuple[str, bytes]]:
    """``(zip path, bytes)`` of every file, as stored (each checked against its checksum)."""
    arch = study.archive
    sha_of = {c["id"]: c["sha256"] for c in doc["captures"]}
    for f in doc["capture_files"]:
        sha = sha_of[f["capture_id"]]
        yield (
            f"files/captures/{sha}/{f['relpath']}",
            _read_checked(arch.path("captures", sha) / f["relpath"], f["sha256"]),
        )
    for r in doc["reconstructions"]:
        folder = arch.path("results", r["key"])
        yield (
            f"files/results/{r['key']}/mesh.ply",
            _read_checked(folder / "mesh.ply", r["mesh_sha256"]),
        )
        yield (
            f"files/results/{r['key']}/result.json",
            _read_checked(folder / "result.json", r["result_sha256"]),
        )
    for c in doc["calibrations"]:
        yield (
            f"files/calibrations/{c['sha256']}/calibration.json",
            _read_checked(arch.path("calibrations", c["sha256"]) / "calibration.json", c["sha256"]),
        )


__all__ = ["ExportSummary", "ImportSummary", "export_study"]
