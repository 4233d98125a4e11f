"""Export a study (or some patients) as one zip, and import it elsewhere with the same IDs.

Zip layout::

    manifest.json        format, study UUID, who/when, identified?, every row (operators by
                         user name), and for each file its SHA-256
    checksums.sha256     "<sha256>  <path>" for every other member (sha256sum -c compatible)
    files/captures/<sha256>/...          the capture folders, byte for byte
    files/results/<key>/mesh.ply, result.json
    files/calibrations/<sha256>/calibration.json

De-identified (the default) follows DICOM PS3.15 Annex E, Basic profile with modified
dates (:mod:`bctscan.store._deid`): no identity rows, no notes unless asked for, dates moved
by a secret whole-day offset per patient, device serials and operator names replaced by
pseudonyms, image metadata removed (pixels unchanged), new checksums; the manifest's
``deidentification`` section lists what was removed and changed. File and folder names are
checksums and keys, never names. ``identified=True`` writes everything as stored (admins
only, audited): the clinic's own copies.

Import keeps the source's audit rows as history (``origin_study``, ``imported_at``), outside
this study's audit chain (:mod:`bctscan.store._audit`).

One module (over 500 lines) on purpose: export and import are the two halves of one zip
format and its checks; keeping them together keeps the format defined in one place.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import stat
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import Date, DateTime, select
from sqlalchemy.orm import InstrumentedAttribute, Session

from bctscan.errors import StoreError
from bctscan.rig._capture_folder import CAPTURE_META, sha256_bytes, sha256_file
from bctscan.store._archive import is_content_address, os_error, safe_relpath, write_synced
from bctscan.store._audit import _iso as _audit_iso
from bctscan.store._audit import content_hash, history_digest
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

FORMAT = "bctscan-study-export"
FORMAT_VERSION = 1
OPERATOR_COLS = ("created_by", "trashed_by", "operator_id")
#: Longest zip entry name, and path component, an import accepts (bytes; file systems allow 255).
MAX_NAME_BYTES, MAX_PART_BYTES = 1024, 255
#: Audit columns that belong to the study a row happened in (its chain), not to the row.
HISTORY_COLS = ("seq", "prev_hash", "content_hash", "row_hash", "imported_at", "redacted_by")


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_study` wrote: the zip, whether it is identified, and its counts."""

    path: Path
    identified: bool
    patients: int
    visits: int
    captures: int
    reconstructions: int
    files: int


@dataclass(frozen=True)
class ImportSummary:
    """What :func:`import_study` added (rows already present, identical, are ``skipped``)."""

    patients: int
    visits: int
    captures: int
    reconstructions: int
    calibrations: int
    skipped: int  #: rows already present here, identical
    files_verified: int


def _row_dict(row, usernames: dict[int, str]) -> dict:
    out = {}
    for col in row.__table__.columns:
        v = getattr(row, col.key)
        if col.key in OPERATOR_COLS:
            v = usernames.get(v) if v is not None else None
        elif isinstance(v, (_dt.datetime, _dt.date)):
            v = v.isoformat()
        out[col.key] = v
    return out


def _row_from(model, d: dict, op_ids: dict[str, int]):
    kw = {}
    for col in model.__table__.columns:
        if col.key not in d:
            continue
        v = d[col.key]
        if col.key in OPERATOR_COLS:
            v = op_ids.get(v) if v is not None else None
        elif v is not None and isinstance(col.type, DateTime):
            v = _dt.datetime.fromisoformat(v)
        elif v is not None and isinstance(col.type, Date):
            v = _dt.date.fromisoformat(v)
        kw[col.key] = v
    return model(**kw)


def export_study(
    study,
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


def _read_checked(src: Path, sha: str) -> bytes:
    from bctscan.store._captures import CapturesMixin

    return CapturesMixin._read_verified(src, sha, "cannot export")


def _identified_files(study, doc: dict):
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


_TS_COLS = ("created_at", "trashed_at", "updated_at")
_AUDIT_DETAIL_KEEP = {
    "kind",
    "study_id",
    "patient",
    "visit",
    "capture",
    "identified",
    "notes",
    "ok",
    "problems",
    "role",
    "history_rows",
}


def _deidentify_rows(deid, doc: dict, owner: dict, *, include_notes: bool) -> None:
    """Shift dates, drop notes and labels, pseudonymise operators, in the row dicts."""
    for table in ("patients", "visits", "calibrations", "captures", "reconstructions", "audit"):
        for d in doc[table]:
            for col in OPERATOR_COLS:
                if d.get(col) is not None:
                    d[col] = deid.pseudonym("op", d[col])
    doc["operators"] = [
        {"username": deid.pseudonym("op", o["username"]), "role": o["role"]}
        for o in doc["operators"]
    ]
    deid.changed["operator names replaced"] += len(doc["operators"])
    for d in doc["patients"]:
        deid.row_dates(d, _TS_COLS, deid.days(d["id"]))
    for d in doc["visits"]:
        deid.row_dates(d, (*_TS_COLS, "date"), deid.days(d["patient_id"]))
        if d.get("notes") and not include_notes:
            deid.removed["visit notes"] += 1
            d["notes"] = None
    for d in doc["captures"]:
        deid.row_dates(d, (*_TS_COLS, "captured_at"), deid.days(owner.get(d["id"])))
    for d in doc["reconstructions"]:
        deid.row_dates(d, _TS_COLS, deid.days(owner.get(d["id"])))
    for d in doc["calibrations"]:
        deid.row_dates(d, _TS_COLS, deid.study_offset)
        if d.get("label"):
            deid.removed["calibration labels"] += 1
            d["label"] = None
    rows = []
    for d in doc["audit"]:
        days = deid.days(owner.get(d.get("entity_id")))
        out = {k: v for k, v in d.items() if k not in HISTORY_COLS}
        out["at"] = deid.shift(d["at"], days)
        out["username"] = deid.pseudonym("op", d.get("username"))
        detail = d.get("detail") or {}
        kept = {k: v for k, v in detail.items() if k in _AUDIT_DETAIL_KEEP}
        deid.removed["audit details"] += len(detail) - len(kept)
        out["detail"] = kept
        rows.append(out)
    doc["audit"] = rows


def _deidentified_files(study, deid, doc: dict, owner: dict):
    """``(zip path, bytes)`` of every file, cleaned (see :mod:`bctscan.store._deid`).

    The row dicts in ``doc`` get the new checksums, content addresses and keys.
    """
    from bctscan.store._deid import IMAGE_SUFFIXES, clean_ply
    from bctscan.store._keys import result_key

    arch = study.archive
    cal_sha: dict[str, str] = {}
    for c in doc["calibrations"]:
        cal_bytes = _read_checked(
            arch.path("calibrations", c["sha256"]) / "calibration.json", c["sha256"]
        )
        try:
            cal = json.loads(cal_bytes)
        except ValueError:
            raise StoreError(
                f"cannot export calibration {c['id']} de-identified: its file is not JSON"
            ) from None
        views = [str(v) for v in cal.get("views_used", [])]
        rejected = [str(v) for v in cal.get("views_rejected", [])]
        cal["views_used"] = [f"view-{i + 1:02d}" for i in range(len(views))]
        cal["views_rejected"] = [
            f"rejected-{i + 1:02d}" + (": " + v.split(": ", 1)[1] if ": " in v else "")
            for i, v in enumerate(rejected)
        ]
        deid.changed["calibration view names replaced"] += len(views) + len(rejected)
        new = json.dumps(deid.scrub(cal, deid.study_offset, where="calibration"), indent=2).encode()
        cal_sha[c["id"]] = c["sha256"] = sha256_bytes(new)
        yield f"files/calibrations/{c['sha256']}/calibration.json", new

    files_of: dict[str, list] = {}
    for f in doc["capture_files"]:
        files_of.setdefault(f["capture_id"], []).append(f)
    new_files_rows = []
    cap_sha: dict[str, str] = {}
    for c in doc["captures"]:
        what = f"capture {c['id']}"
        folder = arch.path("captures", c["sha256"])
        rows = {f["relpath"]: f for f in files_of.get(c["id"], [])}
        data = {rel: _read_checked(folder / rel, f["sha256"]) for rel, f in rows.items()}
        if CAPTURE_META not in data:
            raise StoreError(
                f"cannot export {what}: the database lists no {CAPTURE_META}; "
                "run 'bctscan store verify'"
            )
        meta = json.loads(data[CAPTURE_META])
        days = deid.days(owner.get(c["id"]))
        out: dict[str, bytes] = {}
        frames = {}
        for role, entry in (meta.get("frames") or {}).items():
            e = dict(entry)
            rel = e["file"]
            img = deid.image(f"{what}/{rel}", rel, data[rel], what)
            out[rel] = img
            e["sha256"], e["bytes"] = sha256_bytes(img), len(img)
            if e.get("timestamp") is not None:
                e["timestamp"] = deid.shift(e["timestamp"], days)
            if e.get("serial"):
                deid.changed["device ids replaced"] += 1
                e["serial"] = deid.pseudonym("dev", e["serial"])
            if e.get("extra"):
                deid.removed["camera-specific frame fields"] += len(e["extra"])
            e["extra"] = {}
            frames[role] = e
        rig_rel = meta["rig_profile"]["file"]
        rig = deid.scrub(json.loads(data[rig_rel]), days, where="rig profile")
        out[rig_rel] = json.dumps(rig, indent=2).encode()
        extras = {}
        for rel in meta.get("extra_files") or {}:
            low, b = rel.lower(), data[rel]
            try:
                if low.endswith(IMAGE_SUFFIXES):
                    nb = deid.image(f"{what}/{rel}", rel, b, what)
                elif low.endswith(".json"):
                    nb = json.dumps(deid.scrub(json.loads(b), days, where=rel), indent=2).encode()
                elif low.endswith(".ply"):
                    nb, removed = clean_ply(b)
                    if removed:
                        deid.image_metadata[f"{what}/{rel}"] = removed
                elif low.endswith(".npy"):
                    nb = b
                else:
                    raise ValueError("not a kind of file bctscan can check")
            except ValueError:
                deid.dropped_files.append(f"{what}: {rel}")
                deid.removed["unchecked files"] += 1
                continue
            out[rel], extras[rel] = nb, sha256_bytes(nb)
        if meta.get("meta"):
            deid.removed["capture meta fields"] += len(meta["meta"])
        known = {
            "schema_version",
            "created",
            "frames",
            "skew_s",
            "rig_profile",
            "extra_files",
            "meta",
        }
        deid.removed["unknown capture fields"] += len(set(meta) - known)
        new_meta = {
            "schema_version": meta.get("schema_version"),
            "created": deid.shift(meta.get("created"), days) if meta.get("created") else None,
            "frames": frames,
            "skew_s": meta.get("skew_s"),
            "rig_profile": {"file": rig_rel, "sha256": sha256_bytes(out[rig_rel])},
            "extra_files": extras,
            "meta": {},
        }
        out[CAPTURE_META] = json.dumps(new_meta, indent=2).encode()
        new_sha = sha256_bytes(out[CAPTURE_META])
        cap_sha[c["id"]] = c["sha256"] = new_sha
        if c.get("rig_name"):
            c["rig_name"] = deid.pseudonym("name", c["rig_name"])
        for rel, b in out.items():
            new_files_rows.append(
                {
                    "capture_id": c["id"],
                    "relpath": rel,
                    "role": rows[rel].get("role"),
                    "sha256": sha256_bytes(b),
                    "size": len(b),
                }
            )
            yield f"files/captures/{new_sha}/{rel}", b
    doc["capture_files"][:] = new_files_rows  # in place: the manifest holds this list

    for r in doc["reconstructions"]:
        folder = arch.path("results", r["key"])
        mesh = _read_checked(folder / "mesh.ply", r["mesh_sha256"])
        result = json.loads(_read_checked(folder / "result.json", r["result_sha256"]))
        try:
            mesh, removed = clean_ply(mesh)
        except ValueError:
            raise StoreError(
                f"cannot export reconstruction {r['id']} de-identified: its mesh is not a PLY "
                f"file whose header can be checked"
            ) from None
        if removed:
            deid.image_metadata[f"reconstruction {r['id']}/mesh.ply"] = removed
        days = deid.days(owner.get(r["id"]))
        new_cap = cap_sha[r["capture_id"]]
        new_cal = cal_sha.get(r["calibration_id"]) if r.get("calibration_id") else None
        key = result_key(new_cap, new_cal, r["params"], r["code_version"])
        result.update(
            {
                "key": key,
                "inputs": {"capture_sha256": new_cap, "calibration_sha256": new_cal},
                "mesh": {"file": "mesh.ply", "sha256": sha256_bytes(mesh), "bytes": len(mesh)},
            }
        )
        if result.get("created"):
            result["created"] = deid.shift(result["created"], days)
        rj = json.dumps(result, indent=2, sort_keys=True).encode()
        r.update(
            key=key,
            mesh_sha256=sha256_bytes(mesh),
            mesh_size=len(mesh),
            result_sha256=sha256_bytes(rj),
        )
        yield f"files/results/{key}/mesh.ply", mesh
        yield f"files/results/{key}/result.json", rj


def _read_export(src: Path) -> tuple[zipfile.ZipFile, dict]:
    try:
        zf = zipfile.ZipFile(src)
    except FileNotFoundError:
        raise StoreError(f"export file {src} does not exist") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise StoreError(f"{src} is not a readable zip ({exc}); copy it again") from None
    try:
        # Every entry's path is checked before anything is read or written: a crafted zip
        # ("../../x.pth", "/etc/...", "C:\\...", a symlink) is refused whole.
        for info in zf.infolist():
            name = info.filename
            if len(name.encode()) > MAX_NAME_BYTES or any(
                len(part.encode()) > MAX_PART_BYTES for part in name.split("/")
            ):
                raise StoreError(
                    f"{src}: zip entry {name[:60]!r}... has an overlong name "
                    f"({len(name.encode())} bytes); nothing was imported"
                )
            safe_relpath(name.rstrip("/") if info.is_dir() else name, f"{src}: zip entry")
            if stat.S_ISLNK(info.external_attr >> 16):
                raise StoreError(
                    f"{src}: zip entry {info.filename!r} is a symbolic link; nothing was imported"
                )
        names = set(zf.namelist())
        if "checksums.sha256" not in names or "manifest.json" not in names:
            raise StoreError(f"{src} is not a bctscan study export (manifest or checksums missing)")
        sums = {}
        for line in zf.read("checksums.sha256").decode().splitlines():
            if line.strip():
                sha, path = line.split("  ", 1)
                sums[path] = sha
        for name in names - {"checksums.sha256"}:
            if name.endswith("/"):
                continue
            if name not in sums:
                raise StoreError(
                    f"{src}: {name} is not listed in checksums.sha256; the export was altered"
                )
        for path, sha in sums.items():
            if path not in names:
                raise StoreError(f"{src}: {path} is missing; the export is incomplete")
            if sha256_bytes(zf.read(path)) != sha:
                raise StoreError(
                    f"{src}: {path} is altered (checksum mismatch); copy the export again"
                )
        manifest = json.loads(zf.read("manifest.json"))
        if manifest.get("format") != FORMAT:
            raise StoreError(f"{src} is not a bctscan study export")
        if int(manifest.get("format_version", 0)) > FORMAT_VERSION:
            raise StoreError(f"{src} was written by a newer bctscan; update bctscan to import it")
        for zp, sha in manifest["files"].items():
            if sums.get(zp) != sha:
                raise StoreError(f"{src}: {zp} does not match the manifest; the export was altered")
        _check_names(src, manifest)
    except (zipfile.BadZipFile, KeyError, ValueError, UnicodeDecodeError) as exc:
        zf.close()
        raise StoreError(f"{src} is damaged or not a bctscan study export ({exc!r})") from None
    except BaseException:
        zf.close()
        raise
    return zf, manifest


def _check_names(src: Path, manifest: dict) -> None:
    """Every name the import turns into a path is of its own format, or the import is refused.

    Content addresses are 64 hex digits, capture file paths plain relative paths.
    """
    for kind, key in (
        ("captures", "sha256"),
        ("calibrations", "sha256"),
        ("reconstructions", "key"),
    ):
        for d in manifest.get(kind, []):
            if not is_content_address(d.get(key)):
                raise StoreError(
                    f"{src}: {kind[:-1]} {d.get('id')!r} has an invalid {key} {d.get(key)!r}; "
                    "nothing was imported"
                )
    for f in manifest.get("capture_files", []):
        safe_relpath(f.get("relpath"), f"{src}: capture file of {f.get('capture_id')!r}")


#: The tables an import adds rows to, each keyed by its ``id``.
_ImportedRow = PatientRow | VisitRow | CalibrationRow | CaptureRow | ReconstructionRow


def import_study(study, src: Path) -> ImportSummary:
    """Import an export made by :func:`export_study`, keeping its IDs, and verify it (admin).

    Parameters
    ----------
    study : Study
        The open study, logged in as an admin.
    src : Path
        The export ``.zip``.

    Returns
    -------
    ImportSummary
        The rows added, those already present, and the files verified.

    Raises
    ------
    StoreError
        Not allowed, a damaged or unsafe zip, a row that conflicts with one here (refused
        before anything is imported), or a file that did not arrive intact.
    """
    op = study._require("import exports", "import")
    zf, m = _read_export(Path(src))
    with zf:

        def plan(s: Session):
            """Decide, per row, new / identical (skip) / conflicting (refuse)."""
            new: dict[str, list] = {
                k: [] for k in ("patients", "visits", "calibrations", "captures", "reconstructions")
            }
            skipped = 0
            checks: dict[
                str,
                tuple[
                    type[_ImportedRow],
                    tuple[str, ...],
                    InstrumentedAttribute[str] | None,
                    str | None,
                ],
            ] = {
                "patients": (PatientRow, ("study_id",), PatientRow.study_id, "study_id"),
                "visits": (VisitRow, ("patient_id", "kind", "date"), None, None),
                "calibrations": (CalibrationRow, ("sha256",), CalibrationRow.sha256, "sha256"),
                "captures": (CaptureRow, ("sha256", "visit_id"), CaptureRow.sha256, "sha256"),
                "reconstructions": (
                    ReconstructionRow,
                    ("key", "mesh_sha256"),
                    ReconstructionRow.key,
                    "key",
                ),
            }
            for kind, (model, fields, unique_col, unique_key) in checks.items():
                for d in m[kind]:
                    row = s.get(model, d["id"])
                    if row is not None:
                        theirs = tuple(str(d[f]) for f in fields)
                        ours = tuple(
                            str(
                                getattr(row, f).isoformat()
                                if hasattr(getattr(row, f), "isoformat")
                                else getattr(row, f)
                            )
                            for f in fields
                        )
                        if theirs != ours:
                            raise StoreError(
                                f"cannot import: {kind[:-1]} {d['id']} exists here with different "
                                f"content; nothing was imported"
                            )
                        skipped += 1
                        continue
                    if unique_col is not None:
                        other = s.scalar(select(model.id).where(unique_col == d[unique_key]))
                        if other is not None:
                            raise StoreError(
                                f"cannot import: {kind[:-1]} {d['id']} collides with {other} "
                                f"here ({unique_key} {d[unique_key]}); nothing was imported"
                            )
                    new[kind].append(d)
            return new, skipped

        new, skipped = study._tx(plan, write=False)

        files_by_capture: dict[str, list] = {}
        for f in m["capture_files"]:
            files_by_capture.setdefault(f["capture_id"], []).append(f)
        verified = 0
        with study.archive.put("the import") as put:
            put.is_referenced = study._is_referenced
            try:
                n = 0
                for c in new["captures"]:
                    n += 1
                    stage = put.stage / f"c{n}"
                    listed = files_by_capture.get(c["id"], [])
                    if not any(
                        f["relpath"] == CAPTURE_META and f["sha256"] == c["sha256"] for f in listed
                    ):
                        raise StoreError(
                            f"cannot import: capture {c['id']} has no matching {CAPTURE_META}"
                        )
                    for f in listed:
                        write_synced(
                            stage / f["relpath"],
                            zf.read(f"files/captures/{c['sha256']}/{f['relpath']}"),
                        )
                    put.place(stage, "captures", c["sha256"])
                for r in new["reconstructions"]:
                    n += 1
                    stage = put.stage / f"r{n}"
                    for name in ("mesh.ply", "result.json"):
                        write_synced(stage / name, zf.read(f"files/results/{r['key']}/{name}"))
                    put.place(stage, "results", r["key"])
                for c in new["calibrations"]:
                    n += 1
                    stage = put.stage / f"k{n}"
                    write_synced(
                        stage / "calibration.json",
                        zf.read(f"files/calibrations/{c['sha256']}/calibration.json"),
                    )
                    put.place(stage, "calibrations", c["sha256"])
            except OSError as exc:
                raise os_error(exc, "the import", study.archive.root) from None
            except KeyError as exc:
                raise StoreError(
                    f"cannot import: {src} lacks {exc}; nothing was imported"
                ) from None
            # check what landed before anything is committed
            arch = study.archive
            for c in new["captures"]:
                for f in files_by_capture[c["id"]]:
                    if (
                        sha256_file(arch.path("captures", c["sha256"]) / f["relpath"])
                        != f["sha256"]
                    ):
                        raise StoreError(
                            f"import: capture {c['id']} file {f['relpath']} did not arrive intact"
                        )
                    verified += 1
            for r in new["reconstructions"]:
                folder = arch.path("results", r["key"])
                if (
                    sha256_file(folder / "mesh.ply") != r["mesh_sha256"]
                    or sha256_file(folder / "result.json") != r["result_sha256"]
                ):
                    raise StoreError(f"import: reconstruction {r['id']} did not arrive intact")
                verified += 2
            for c in new["calibrations"]:
                if (
                    sha256_file(arch.path("calibrations", c["sha256"]) / "calibration.json")
                    != c["sha256"]
                ):
                    raise StoreError(f"import: calibration {c['id']} did not arrive intact")
                verified += 1

            # identities sealed with this study's key (checked before anything is committed)
            identity_rows = (
                study.identity_rows_for_import(m["identities"]) if m.get("identified") else []
            )

            def commit(s: Session):
                op_ids = {r.username: r.id for r in s.scalars(select(OperatorRow))}
                for o in m["operators"]:
                    if o["username"] not in op_ids:
                        row = OperatorRow(
                            username=o["username"],
                            role=o["role"],
                            password_hash=None,
                            active=False,
                            created_at=utcnow(),
                        )
                        s.add(row)
                        s.flush()
                        op_ids[row.username] = row.id
                new_pids = {d["id"] for d in new["patients"]}
                for d in new["patients"]:
                    s.add(_row_from(PatientRow, d, op_ids))
                s.flush()
                for row in identity_rows:
                    if row.patient_id in new_pids:
                        s.add(row)
                for d in new["visits"]:
                    s.add(_row_from(VisitRow, d, op_ids))
                for d in new["calibrations"]:
                    s.add(_row_from(CalibrationRow, d, op_ids))
                s.flush()
                new_cids = {d["id"] for d in new["captures"]}
                for d in new["captures"]:
                    s.add(_row_from(CaptureRow, d, op_ids))
                s.flush()
                for f in m["capture_files"]:
                    if f["capture_id"] in new_cids:
                        s.add(_row_from(CaptureFileRow, f, op_ids))
                for d in new["reconstructions"]:
                    s.add(_row_from(ReconstructionRow, d, op_ids))
                s.flush()
                # the source's audit rows are history: kept, marked with where they came
                # from and when they arrived, outside this study's chain; the import event
                # (a link of the chain) records their digest
                arrived = utcnow()
                hashes = []
                for a in m["audit"]:
                    if s.get(AuditRow, a["id"]) is None:
                        row = _row_from(
                            AuditRow, {k: v for k, v in a.items() if k not in HISTORY_COLS}, op_ids
                        )
                        row.origin_study = a.get("origin_study") or m["study_uuid"]
                        row.imported_at = arrived
                        row.content_hash = content_hash(row)
                        hashes.append(row.content_hash)
                        s.add(row)
                study._audit(
                    s,
                    "import",
                    "study",
                    m["study_uuid"],
                    file=Path(src).name,
                    identified=bool(m.get("identified")),
                    by=op.username,
                    history_rows=len(hashes),
                    history_sha256=history_digest(hashes),
                    imported_at=_audit_iso(arrived),
                )

            study._tx(commit)
            put.done()
    return ImportSummary(
        len(new["patients"]),
        len(new["visits"]),
        len(new["captures"]),
        len(new["reconstructions"]),
        len(new["calibrations"]),
        skipped,
        verified,
    )
