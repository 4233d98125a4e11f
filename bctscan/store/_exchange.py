"""The study export zip: its layout, format version, and how rows are written and read.

Zip layout::

    manifest.json        format, study UUID, who/when, identified?, every row (operators by
                         user name), and for each file its SHA-256
    checksums.sha256     "<sha256>  <path>" for every other member (sha256sum -c compatible)
    files/captures/<sha256>/...          the capture folders, byte for byte
    files/results/<key>/mesh.ply, result.json
    files/calibrations/<sha256>/calibration.json

Written by :func:`bctscan.store._export.export_study` (de-identified by
:mod:`bctscan.store._export_deid`) and read by :func:`bctscan.store._import.import_study`;
what both must agree on is here.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import Date, DateTime

from bctscan.store._base import StudyBase

FORMAT = "bctscan-study-export"
FORMAT_VERSION = 1
OPERATOR_COLS = ("created_by", "trashed_by", "operator_id")
#: Longest zip entry name, and path component, an import accepts (bytes; file systems allow 255).
MAX_NAME_BYTES, MAX_PART_BYTES = 1024, 255
#: Audit columns that belong to the study a row happened in (its chain), not to the row.
HISTORY_COLS = ("seq", "prev_hash", "content_hash", "row_hash", "imported_at", "redacted_by")


@dataclass(frozen=True)
class ExportSummary:
    """What an export wrote: the zip, whether it is identified, and its counts.

    Returned by :func:`~bctscan.store._export.export_study` (:meth:`Study.export`).
    """

    path: Path
    identified: bool
    patients: int
    visits: int
    captures: int
    reconstructions: int
    files: int


@dataclass(frozen=True)
class ImportSummary:
    """What an import added (rows already present, identical, are ``skipped``).

    Returned by :func:`~bctscan.store._import.import_study` (:meth:`Study.import_zip`).
    """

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


def _read_checked(src: Path, sha: str) -> bytes:
    return StudyBase._read_verified(src, sha, "cannot export")
