"""Study verification: every archived file against its checksum, the database against the archive.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import select, text
from sqlalchemy.orm import Session

from bctscan.rig._capture_folder import (
    CAPTURE_META,
    sha256_file,
)
from bctscan.store._base import StudyBase
from bctscan.store._models import (
    CalibrationRow,
    CaptureFileRow,
    CaptureRow,
    ReconstructionRow,
)
from bctscan.store._records import (
    Patient,
    VerifyReport,
)

if TYPE_CHECKING:
    from bctscan.store._backup import BackupSummary
    from bctscan.store._purge import PurgeSummary
    from bctscan.store._study import Study


class VerifyMixin(StudyBase):
    """The consistency checks of a :class:`~bctscan.store.Study`."""

    # ------------------------------------------------------------------ verify -------
    def verify(self, *, read_only: bool = False) -> VerifyReport:
        """Check the whole study.

        Every archived file against the checksum in the database (missing, altered), every
        folder in the archive against the database (extra), the audit chain, and the
        database itself. Needs no login.

        Parameters
        ----------
        read_only : bool, default False
            Do not record the check in the audit log (a study opened with
            :meth:`open_read_only` never does).

        Returns
        -------
        VerifyReport
            The problems and debris found, and what was checked.
        """
        rep = VerifyReport()
        archive = self.archive
        scanned = {kind: archive.items(kind) for kind in ("captures", "results", "calibrations")}
        in_flight = self._in_flight_targets()
        rep.debris = archive.debris()

        def rows(s: Session):
            caps = {r.sha256: r.id for r in s.scalars(select(CaptureRow))}
            files: dict[str, list] = {}
            for f in s.scalars(select(CaptureFileRow)):
                files.setdefault(f.capture_id, []).append((f.relpath, f.sha256))
            recs = [
                (r.id, r.key, r.mesh_sha256, r.result_sha256)
                for r in s.scalars(select(ReconstructionRow))
            ]
            cals = [(r.id, r.sha256) for r in s.scalars(select(CalibrationRow))]
            return caps, files, recs, cals

        caps, files, recs, cals = self._tx(rows, write=False)
        rep.problems += self._db_check()
        from bctscan.store._audit import chain_problems

        chain, rep.audit_head, rep.audit_rows = self._tx(chain_problems, write=False)
        rep.problems += chain

        def check_file(p: Path, digest: str, owner: str) -> None:
            rep.files_checked += 1
            if not p.is_file():
                rep.problems.append(f"{owner}: {p} is missing")
            elif sha256_file(p) != digest:
                rep.problems.append(f"{owner}: {p} is altered (checksum mismatch)")

        def check_extra(folder: Path, expected: set[str], owner: str) -> None:
            if folder.is_dir():
                for p in sorted(folder.rglob("*")):
                    if p.is_file() and p.relative_to(folder).as_posix() not in expected:
                        rep.problems.append(
                            f"{owner}: {p} is an extra file the study does not list"
                        )

        for sha, cid in caps.items():
            rep.captures += 1
            folder = archive.path("captures", sha)
            listed = files.get(cid, [])
            if not folder.is_dir():
                rep.problems.append(f"capture {cid}: folder {folder} is missing")
                continue
            for rel, digest in listed:
                check_file(folder / rel, digest, f"capture {cid}")
            if not any(rel == CAPTURE_META for rel, _ in listed):
                rep.problems.append(f"capture {cid}: the database lists no {CAPTURE_META}")
            check_extra(folder, {rel for rel, _ in listed}, f"capture {cid}")
        for rid, key, mesh_sha, res_sha in recs:
            rep.reconstructions += 1
            folder = archive.path("results", key)
            check_file(folder / "mesh.ply", mesh_sha, f"reconstruction {rid}")
            check_file(folder / "result.json", res_sha, f"reconstruction {rid}")
            check_extra(folder, {"mesh.ply", "result.json"}, f"reconstruction {rid}")
        for cid, sha in cals:
            rep.calibrations += 1
            folder = archive.path("calibrations", sha)
            check_file(folder / "calibration.json", sha, f"calibration {cid}")
            check_extra(folder, {"calibration.json"}, f"calibration {cid}")
        from bctscan.store._archive import KINDS, LOST, PENDING, STAGING

        if archive.root.is_dir():
            for p in sorted(archive.root.iterdir()):
                if p.name not in (*KINDS, LOST, PENDING, STAGING):
                    rep.problems.append(f"{p} is extra: the archive holds nothing of that name")
        known = {
            "captures": set(caps),
            "results": {k for _, k, _, _ in recs},
            "calibrations": {s for _, s in cals},
        }
        for kind, entries in scanned.items():
            for name, path in entries:
                if name in known[kind] or (kind, name) in in_flight:
                    continue
                if path.exists():
                    rep.problems.append(f"{path} is extra: the study database does not know it")
        if not (read_only or getattr(self, "_read_only", False)):
            self._tx(
                lambda s: self._audit(
                    s, "verify", "study", self.uuid, ok=rep.ok, problems=len(rep.problems)
                )
            )
        return rep

    @classmethod
    def open_read_only(
        cls, location: str | os.PathLike | None = None, *, archive: str | os.PathLike | None = None
    ) -> Study:
        """Open a study only to :meth:`verify` it.

        Nothing is written (no migration, no recovery, no audit row, no lock or journal
        file), so it works on a read-only copy. Any change raises StoreError. The schema must
        be this bctscan's newest.

        Parameters
        ----------
        location : str or path-like, optional
            A study folder, its database file, or a database URL; default: the default
            location.
        archive : str or path-like, optional
            The archive folder, if not the one beside the SQLite database.

        Returns
        -------
        Study
            Opened read-only.
        """
        from bctscan.store._backup import open_read_only

        return open_read_only(cls, location, archive)

    def backup(self, dest: str | os.PathLike) -> BackupSummary:
        """Write a consistent copy of this SQLite study as the new study folder ``dest``.

        A database snapshot + every archive file it lists, each checksum re-checked, fsynced;
        safe while other processes write. Recorded in the audit log. PostgreSQL: use
        ``pg_dump`` (see ``docs/store.md``).

        Parameters
        ----------
        dest : str or path-like
            The backup folder; it must not exist or be empty.

        Returns
        -------
        BackupSummary
            The folder written and what it holds.
        """
        from bctscan.store._backup import backup_study

        return backup_study(self, Path(dest))

    def purge_patient(self, patient: Patient | str, *, reason: str) -> PurgeSummary:
        """Consent withdrawn: delete the patient and everything recorded of them for good.

        The patient, identity, visits, captures, results and their archive folders (admin
        only; unlike :meth:`trash`, not reversible), leaving an anonymous tombstone and a
        redacted, still verifiable audit log. See :mod:`bctscan.store._purge`.

        Parameters
        ----------
        patient : Patient or str
            The record, its id or its study ID.
        reason : str
            Why (e.g. ``"consent withdrawn"``); kept in the audit log, so it must not
            identify the patient.

        Returns
        -------
        PurgeSummary
            What was deleted.
        """
        from bctscan.store._purge import purge_patient

        return purge_patient(self, patient, reason=reason)

    def _in_flight_targets(self) -> set[tuple[str, str]]:
        from bctscan.store._archive import PENDING, _try_lock

        out = set()
        for lock_path in (self.archive.root / PENDING).glob("*.lock"):
            try:
                fd = os.open(
                    lock_path, os.O_RDONLY if getattr(self, "_read_only", False) else os.O_RDWR
                )
            except OSError:  # gone meanwhile, or unreadable (a read-only copy): not a live save
                continue
            try:
                if _try_lock(fd):
                    continue  # nobody holds it: settled by the next open()
            finally:
                os.close(fd)
            try:
                doc = json.loads(lock_path.with_suffix(".json").read_text())
                out |= {(t["kind"], t["name"]) for t in doc.get("targets", [])}
            except (OSError, ValueError, KeyError, TypeError):
                pass
        return out

    def _db_check(self) -> list[str]:
        if self._engine.dialect.name != "sqlite":
            return []
        with self._engine.connect() as conn:
            res = [r[0] for r in conn.execute(text("PRAGMA integrity_check"))]
            fks = list(conn.execute(text("PRAGMA foreign_key_check")))
            conn.rollback()
        out = [] if res == ["ok"] else [f"database {self._display}: {r}" for r in res]
        out += [
            f"database {self._display}: row {r[1]} of {r[0]} refers to a missing {r[2]}"
            for r in fks
        ]
        return out
