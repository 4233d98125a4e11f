"""The de-identified form of an export: rows and files cleaned (:mod:`bctscan.store._deid`).

DICOM PS3.15 Annex E, Basic profile with modified dates: no identity rows, no notes unless
asked for, dates moved by a secret whole-day offset per patient, device serials and operator
names replaced by pseudonyms, image metadata removed (pixels unchanged), new checksums,
content addresses and result keys. File and folder names are checksums and keys, never names.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import TYPE_CHECKING

from bctscan.errors import StoreError
from bctscan.rig._capture_folder import CAPTURE_META, sha256_bytes
from bctscan.store._exchange import HISTORY_COLS, OPERATOR_COLS, _read_checked

if TYPE_CHECKING:
    from bctscan.store._deid import Deidentifier
    from bctscan.store._study import Study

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


def _deidentify_rows(deid: Deidentifier, doc: dict, owner: dict, *, include_notes: bool) -> None:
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


def _deidentified_files(
    study: Study, deid: Deidentifier, doc: dict, owner: dict
) -> Iterator[tuple[str, bytes]]:
    """``(zip path, bytes)`` of every file, cleaned (see :mod:`bctscan.store._deid`).

    The row dicts in ``doc`` get the new checksums, content addresses and keys.
    """
    from bctscan.store._clean import IMAGE_SUFFIXES, clean_ply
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
