"""Import a study export (:mod:`bctscan.store._exchange`) with the same IDs, and verify it.

Every name and checksum in the zip is checked before anything is written; a row that
conflicts with one here refuses the whole import. The source's audit rows are kept as
history (``origin_study``, ``imported_at``), outside this study's audit chain
(:mod:`bctscan.store._audit`).
"""

from __future__ import annotations

import json
import stat
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import select
from sqlalchemy.orm import InstrumentedAttribute, Session

from bctscan.errors import StoreError
from bctscan.rig._capture_folder import CAPTURE_META, sha256_bytes, sha256_file
from bctscan.store._archive import is_content_address, os_error, safe_relpath, write_synced
from bctscan.store._audit import _iso as _audit_iso
from bctscan.store._audit import content_hash, history_digest
from bctscan.store._exchange import (
    FORMAT,
    FORMAT_VERSION,
    HISTORY_COLS,
    MAX_NAME_BYTES,
    MAX_PART_BYTES,
    ImportSummary,
    _row_from,
)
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


def import_study(study: Study, src: Path) -> ImportSummary:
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
                for ident_row in identity_rows:
                    if ident_row.patient_id in new_pids:
                        s.add(ident_row)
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
