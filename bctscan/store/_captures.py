"""Study captures: archived once, every file checked against its checksum.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan._json import jsonable
from bctscan.errors import (
    InputError,
    StoreError,
)
from bctscan.rig._capture_folder import (
    CAPTURE_META,
    RIG_PROFILE,
    CaptureFolder,
    sha256_bytes,
    sha256_file,
    write_capture,
)
from bctscan.store._archive import Put, os_error, write_synced
from bctscan.store._calibrations import CalibrationsMixin
from bctscan.store._common import _id_of, _new_id
from bctscan.store._models import (
    CalibrationRow,
    CaptureFileRow,
    CaptureRow,
    PatientRow,
    VisitRow,
    utcnow,
)
from bctscan.store._records import (
    Calibration,
    Capture,
    Operator,
    Visit,
)

if TYPE_CHECKING:
    from bctscan.rig._profile import RigProfile
    from bctscan.rig._rig import StereoShot


@dataclass(frozen=True)
class _StagedCapture:
    """A capture written and checked under a save's staging folder, not yet recorded.

    Attributes
    ----------
    folder : pathlib.Path
        The staged capture folder.
    sha256 : str
        Checksum of its ``capture.json``: its name in the archive.
    files : dict of str -> (str or None, str)
        ``{relpath: (role, sha256)}`` of every file it lists.
    sizes : dict of str -> int
        Each file's size in bytes.
    captured_at : datetime.datetime or None
        The earliest frame's time stamp, UTC.
    skew_s : float or None
        Time between the two cameras' frames, seconds.
    rig_name : str or None
        The rig profile's name.
    """

    folder: Path
    sha256: str
    files: dict[str, tuple[str | None, str]]
    sizes: dict[str, int]
    captured_at: _dt.datetime | None
    skew_s: float | None
    rig_name: str | None


class CapturesMixin(CalibrationsMixin):
    """The capture folders of a :class:`~bctscan.store.Study` (with their calibrations)."""

    # ------------------------------------------------------------------ captures -----
    def add_capture(
        self,
        visit: Visit | str,
        shot: StereoShot | None = None,
        profile: RigProfile | None = None,
        *,
        folder: str | os.PathLike | None = None,
        qa: dict | None = None,
        calibration: Calibration | str | None = None,
        extra_files: dict[str, bytes] | None = None,
        meta: dict | None = None,
    ) -> Capture:
        """Archive a capture and record it; returns only once files and row are both safe.

        Give either ``shot`` with its ``profile``, or ``folder``. Audited as a 'create'.

        Parameters
        ----------
        visit : Visit or str
            The visit (or its id) the capture belongs to; neither it nor its patient may be
            in the trash.
        shot : StereoShot, optional
            The pictures just taken, written into a new capture folder.
        profile : RigProfile, optional
            The rig profile in force; required with ``shot``.
        folder : path, optional
            An existing capture folder, copied and checked file by file.
        qa : dict, optional
            QA flags of the capture (JSON-able).
        calibration : Calibration or str, optional
            The stored calibration (or its id) in force.
        extra_files : dict of relative path -> bytes, optional
            With ``shot``: more files to include (checksummed like the images).
        meta : dict, optional
            With ``shot``: extra metadata stored in ``capture.json`` (no names).

        Returns
        -------
        Capture
            The new record.

        Raises
        ------
        InputError
            Both or neither of ``shot`` and ``folder``, or ``shot`` without ``profile``.
        StoreError
            Not logged in or not allowed, disk full, damaged source folder, unknown/trashed
            visit or calibration, duplicate capture.
        """
        op = self._require("add captures", "create")
        if (shot is None) == (folder is None):
            raise InputError("add_capture needs either shot= (with profile=) or folder=, not both")
        qa = jsonable(qa or {})

        def check(s: Session):
            v = self._get(s, VisitRow, visit, "visit")
            p = self._get(s, PatientRow, v.patient_id, "patient")
            if v.trashed_at is not None or p.trashed_at is not None:
                raise StoreError(f"visit {v.id} (or its patient) is in the trash; restore it first")
            cal_id = (
                self._get(s, CalibrationRow, calibration, "calibration").id
                if calibration is not None
                else None
            )
            return v.id, cal_id

        visit_id, cal_id = self._tx(check, write=False)

        with self.archive.put("capture") as put:
            put.is_referenced = self._is_referenced
            if shot is not None:
                if profile is None:
                    raise InputError("add_capture(shot=...) needs the rig profile= in force")
                staged = self._stage_capture(
                    put, shot=shot, profile=profile, extra_files=extra_files, meta=meta
                )
            else:
                assert folder is not None  # checked above: a shot or a folder, never both
                staged = self._stage_capture(put, folder=Path(folder))
            sha = staged.sha256
            dup = self._tx(
                lambda s: s.scalar(select(CaptureRow.id).where(CaptureRow.sha256 == sha)),
                write=False,
            )
            if dup is not None:
                raise StoreError(
                    f"this capture is already in the study as capture {dup} "
                    f"(restore it from the trash if it was deleted)"
                )
            put.place(staged.folder, "captures", sha, synced=shot is not None)

            def fn(s: Session) -> Capture:
                dup = s.scalar(select(CaptureRow.id).where(CaptureRow.sha256 == sha))
                if dup is not None:
                    raise StoreError(f"this capture is already in the study as capture {dup}")
                return self._capture(s, self._insert_capture(s, staged, visit_id, cal_id, qa, op))

            rec = self._tx(fn)
            put.done()
        return rec

    def _stage_capture(
        self,
        put: Put,
        *,
        shot: StereoShot | None = None,
        profile: RigProfile | None = None,
        folder: Path | None = None,
        extra_files: dict[str, bytes] | None = None,
        meta: dict | None = None,
    ) -> _StagedCapture:
        """Write a capture (a new shot, or a copy of ``folder``) under ``put``'s staging folder.

        Every file is checked against the capture's checksums before anything else happens;
        the folder is not placed yet (the caller does, once it knows it wants it).
        """
        stage = put.stage / "capture"
        try:
            if shot is not None:
                assert profile is not None, "a shot is written with its rig profile"
                write_capture(stage, shot, profile, extra_files=extra_files, meta=meta)
            else:
                assert folder is not None, "either a shot or a folder"
                self._copy_capture_folder(folder, stage)
        except OSError as exc:
            raise os_error(exc, "the capture", self.archive.root) from None
        cf = CaptureFolder(stage)
        problems = cf.verify()
        if problems:
            raise StoreError(
                f"capture did not reach the archive intact ({problems[0]}); nothing was saved"
            )
        files = self._listed_files(cf)
        stamps = [e.get("timestamp") for e in cf.frames.values() if e.get("timestamp")]
        try:
            rig_name = json.loads((stage / RIG_PROFILE).read_text()).get("name")
        except (OSError, ValueError):
            rig_name = None
        return _StagedCapture(
            folder=stage,
            sha256=files[CAPTURE_META][1],
            files=files,
            sizes={rel: (stage / rel).stat().st_size for rel in files},
            captured_at=_dt.datetime.fromtimestamp(min(stamps), _dt.UTC) if stamps else None,
            skew_s=cf.skew_s,
            rig_name=rig_name,
        )

    def _insert_capture(
        self,
        s: Session,
        staged: _StagedCapture,
        visit_id: str,
        cal_id: str | None,
        qa: dict,
        op: Operator,
    ) -> CaptureRow:
        """Add the rows of a staged (and placed) capture and its files; audited."""
        row = CaptureRow(
            id=_new_id(),
            visit_id=visit_id,
            sha256=staged.sha256,
            calibration_id=cal_id,
            operator_id=op.id,
            captured_at=staged.captured_at,
            skew_s=staged.skew_s,
            rig_name=staged.rig_name,
            qa=qa,
            created_at=utcnow(),
        )
        s.add(row)
        s.flush()
        for rel, (role, digest) in staged.files.items():
            s.add(
                CaptureFileRow(
                    capture_id=row.id,
                    relpath=rel,
                    role=role,
                    sha256=digest,
                    size=staged.sizes[rel],
                )
            )
        self._audit(s, "create", "capture", row.id, visit=visit_id, sha256=staged.sha256)
        s.flush()
        return row

    @staticmethod
    def _listed_files(cf: CaptureFolder) -> dict[str, tuple[str | None, str]]:
        """``{relpath: (role, sha256)}`` of every file the capture lists, plus capture.json."""
        out: dict[str, tuple[str | None, str]] = {}
        for role, e in cf.frames.items():
            out[e["file"]] = (role, e["sha256"])
        out[RIG_PROFILE] = ("rig", cf.meta["rig_profile"]["sha256"])
        for rel, digest in cf.meta.get("extra_files", {}).items():
            out[rel] = (None, digest)
        out[CAPTURE_META] = ("meta", sha256_file(cf.path / CAPTURE_META))
        return out

    def _copy_capture_folder(self, src: Path, dest: Path) -> None:
        try:
            cf = CaptureFolder(src)
        except InputError as exc:
            raise StoreError(str(exc)) from None
        problems = cf.verify()
        if problems:
            raise StoreError(f"capture folder {src} is damaged ({problems[0]}); it was not added")
        for rel, (_role, digest) in self._listed_files(cf).items():
            rel_path = Path(rel)
            if rel_path.is_absolute() or ".." in rel_path.parts:
                raise StoreError(
                    f"capture folder {src} lists a file outside itself ({rel}); it was not added"
                )
            data = (src / rel_path).read_bytes()
            if sha256_bytes(data) != digest:
                raise StoreError(
                    f"{src / rel_path} changed while it was being copied; add it again"
                )
            write_synced(dest / rel_path, data)

    def capture(self, capture_id: str) -> Capture:
        """Look up a stored capture by id.

        Parameters
        ----------
        capture_id : str
            The capture's id.

        Returns
        -------
        Capture
            The record (trashed or not), with its files and checksums.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or no capture has this id.
        """
        self._require("look up captures")
        return self._tx(
            lambda s: self._capture(s, self._get(s, CaptureRow, capture_id, "capture")), write=False
        )

    def captures(self, visit: Visit | str, *, include_trashed: bool = False) -> list[Capture]:
        """List a visit's captures, oldest first.

        Parameters
        ----------
        visit : Visit or str
            The visit (or its id).
        include_trashed : bool, default False
            Also list captures in the trash.

        Returns
        -------
        list of Capture
            The records, by creation time; empty for an unknown visit.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("list captures")

        def fn(s: Session):
            q = (
                select(CaptureRow)
                .where(CaptureRow.visit_id == _id_of(visit))
                .order_by(CaptureRow.created_at)
            )
            if not include_trashed:
                q = q.where(CaptureRow.trashed_at.is_(None))
            return [self._capture(s, r) for r in s.scalars(q)]

        return self._tx(fn, write=False)

    def capture_folder(self, capture: Capture | str) -> CaptureFolder:
        """Open the capture's read-only folder, after checking every file's checksum.

        Recorded as a 'view'.

        Parameters
        ----------
        capture : Capture or str
            The stored capture (or its id).

        Returns
        -------
        CaptureFolder
            The capture's folder in the archive (not to be written to).

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, the capture is not in the study, or a file is missing or
            altered.
        """
        self._require("open captures")
        rec = capture if isinstance(capture, Capture) else self.capture(capture)
        for rel, digest in rec.files.items():
            p = rec.path / rel
            if not p.is_file():
                raise StoreError(f"capture {rec.id}: {p} is missing; run 'bctscan store verify'")
            if sha256_file(p) != digest:
                raise StoreError(
                    f"capture {rec.id}: {p} was altered (checksum mismatch); "
                    f"run 'bctscan store verify'"
                )
        self._tx(lambda s: self._audit(s, "view", "capture", rec.id))
        return CaptureFolder(rec.path)

    def read_capture_file(self, capture: Capture | str, name: str) -> bytes:
        """Read one capture file, checked against its checksum; recorded as a 'view'.

        Parameters
        ----------
        capture : Capture or str
            The stored capture (or its id).
        name : str
            ``"left"``, ``"right"``, ``"side"`` (the image of that camera), or a path
            relative to the capture folder.

        Returns
        -------
        bytes
            The file's content.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, the capture is not in the study or has no such file, or
            the file is missing or altered.
        """
        self._require("open captures")
        rec = capture if isinstance(capture, Capture) else self.capture(capture)
        rel = next((r for r in rec.files if Path(r).stem == name and "/" not in r), name)
        if rel not in rec.files:
            raise StoreError(f"capture {rec.id} has no file {name!r}")
        data = self._read_verified(rec.path / rel, rec.files[rel], f"capture {rec.id}")
        self._tx(lambda s: self._audit(s, "view", "capture", rec.id, file=rel))
        return data
