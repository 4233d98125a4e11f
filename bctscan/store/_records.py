"""Plain, frozen records the store API returns (never live ORM objects: nothing leaks)."""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path


def aware(t: _dt.datetime | None) -> _dt.datetime | None:
    """SQLite hands back naive datetimes; all of ours are UTC.

    Parameters
    ----------
    t : datetime or None
        A datetime from the database.

    Returns
    -------
    datetime or None
        ``t`` with UTC as its time zone if it had none; None stays None.
    """
    if t is None or t.tzinfo is not None:
        return t
    return t.replace(tzinfo=_dt.UTC)


def utc(t: _dt.datetime) -> _dt.datetime:
    """:func:`aware` for a column that is never null.

    Parameters
    ----------
    t : datetime
        A datetime from the database.

    Returns
    -------
    datetime
        ``t`` with UTC as its time zone if it had none.
    """
    return t if t.tzinfo is not None else t.replace(tzinfo=_dt.UTC)


class _Trashable:
    """Records that can be moved to the trash (``trashed_at`` set) and restored."""

    trashed_at: _dt.datetime | None

    @property
    def trashed(self) -> bool:
        """True while in the trash."""
        return self.trashed_at is not None


@dataclass(frozen=True)
class Operator:
    """A person who logs in.

    ``role`` is ``"nurse"``, ``"researcher"`` or ``"admin"``; ``active`` False once disabled.
    :meth:`Study.operators` also fills ``failed_logins`` (in a row, since the last success or
    unlock) and ``locked`` (after 10: an admin must unlock).
    """

    id: int
    username: str
    role: str
    full_name: str | None
    active: bool
    failed_logins: int = 0
    locked: bool = False


@dataclass(frozen=True)
class Identity:
    """Identifying fields of a patient.

    Only nurses and admins can read or set them; they never appear in file names, folder
    names or de-identified exports.
    """

    name: str | None = None
    birth_date: _dt.date | None = None
    hospital_number: str | None = None


@dataclass(frozen=True)
class Patient(_Trashable):
    """A patient known by a pseudonymous ``study_id`` (e.g. ``"BCT-0042"``)."""

    id: str
    study_id: str
    created_at: _dt.datetime
    trashed_at: _dt.datetime | None = None


@dataclass(frozen=True)
class Visit(_Trashable):
    """One examination: ``kind`` is ``"pre-op"``, ``"post-op"`` or ``"follow-up"``."""

    id: str
    patient_id: str
    kind: str
    date: _dt.date
    notes: str | None
    created_at: _dt.datetime
    trashed_at: _dt.datetime | None = None


@dataclass(frozen=True)
class Calibration(_Trashable):
    """A stereo calibration file kept in the archive (``path`` is its calibration.json)."""

    id: str
    sha256: str
    calib_id: str | None
    rms_px: float | None
    label: str | None
    path: Path
    created_at: _dt.datetime
    trashed_at: _dt.datetime | None = None


@dataclass(frozen=True)
class Capture(_Trashable):
    """One stereo shot in the archive, immutable.

    ``sha256`` (the SHA-256 of its ``capture.json``, which lists every file's SHA-256) is its
    content address; ``path`` its read-only capture folder; ``files`` maps each relative path
    to its SHA-256; ``qa`` holds the QA flags given when it was saved.
    """

    id: str
    visit_id: str
    sha256: str
    path: Path
    captured_at: _dt.datetime | None
    created_at: _dt.datetime
    operator: str | None
    qa: dict
    skew_s: float | None
    rig_name: str | None
    calibration_id: str | None
    files: dict[str, str] = field(default_factory=dict)
    trashed_at: _dt.datetime | None = None


@dataclass(frozen=True)
class StoredReconstruction(_Trashable):
    """A stored result (the study's record of a :class:`bctscan.recon.Reconstruction`).

    ``key`` = SHA-256 of (input checksums, params, code version); ``mesh_path`` is the read-only
    ``mesh.ply``.
    """

    id: str
    capture_id: str
    calibration_id: str | None
    key: str
    params: dict
    code_version: str
    mesh_sha256: str
    mesh_path: Path
    metrics: dict
    qa: dict
    timings: dict | None
    created_at: _dt.datetime
    trashed_at: _dt.datetime | None = None


@dataclass(frozen=True)
class SavedScan:
    """What :meth:`Study.save_scan` stored.

    The capture, the calibration in force (or None) and the accepted reconstruction. Saving
    the same scan again gives the same records.
    """

    capture: Capture
    calibration: Calibration | None
    reconstruction: StoredReconstruction


@dataclass(frozen=True)
class AuditEvent:
    """Who did what when.

    ``action``: create, view, update, export, import, delete, restore, login, login-failed.
    """

    id: str
    at: _dt.datetime
    username: str | None
    action: str
    entity_type: str
    entity_id: str | None
    detail: dict
    origin_study: str | None = None  #: imported history: the study it happened in
    imported_at: _dt.datetime | None = None  #: imported history: when it arrived here


@dataclass
class VerifyReport:
    """What :meth:`Study.verify` found.

    ``problems`` (missing, altered or extra files, database damage) make ``ok`` False;
    ``debris`` lists harmless leftovers of interrupted saves (never part of the study).
    """

    problems: list[str] = field(default_factory=list)
    debris: list[str] = field(default_factory=list)
    files_checked: int = 0
    captures: int = 0
    reconstructions: int = 0
    calibrations: int = 0
    audit_rows: int = 0  #: links of the audit chain checked
    audit_head: str | None = None  #: SHA-256 of the newest link (note it to detect a rewrite)

    @property
    def ok(self) -> bool:
        """True when no problem was found (debris does not count).

        Returns
        -------
        bool
        """
        return not self.problems

    def format(self) -> str:
        """The report as text, one line per problem or note.

        Returns
        -------
        str
            A summary line (``OK`` or ``DAMAGED`` and the counts), the audit chain, then the
            problems and notes.
        """
        head = (
            f"{'OK' if self.ok else 'DAMAGED'}: {self.captures} captures, "
            f"{self.reconstructions} reconstructions, {self.calibrations} calibrations, "
            f"{self.files_checked} files checked, {len(self.problems)} problems"
        )
        lines = [head]
        if self.audit_head:
            lines.append(f"  audit chain: {self.audit_rows} rows, head {self.audit_head}")
        lines += [f"  problem: {p}" for p in self.problems]
        lines += [f"  note: {d}" for d in self.debris]
        return "\n".join(lines)
