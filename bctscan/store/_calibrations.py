"""Study calibrations: archived once, by the checksum of their file, and read back checked.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan.rig._capture_folder import sha256_bytes
from bctscan.store._archive import Put, os_error, write_synced
from bctscan.store._base import StudyBase
from bctscan.store._common import _new_id
from bctscan.store._models import (
    CalibrationRow,
    utcnow,
)
from bctscan.store._records import (
    Calibration,
    Operator,
)

if TYPE_CHECKING:
    from bctscan.calib._format import StereoCalibration


def _calibration_bytes(
    calibration: StereoCalibration | str | os.PathLike,
) -> tuple[StereoCalibration, bytes]:
    """A calibration and the exact bytes to archive: its JSON file's, or its JSON form."""
    from bctscan.calib._format import StereoCalibration

    if isinstance(calibration, StereoCalibration):
        return calibration, json.dumps(calibration.to_dict(), indent=2).encode()
    path = Path(calibration)
    return StereoCalibration.load(path), path.read_bytes()


class CalibrationsMixin(StudyBase):
    """The stereo calibrations of a :class:`~bctscan.store.Study`."""

    # ------------------------------------------------------------------ calibrations -
    def add_calibration(
        self, calibration: StereoCalibration | str | os.PathLike, *, label: str | None = None
    ) -> Calibration:
        """Archive a stereo calibration; the same file added twice gives the same record.

        Parameters
        ----------
        calibration : StereoCalibration or path
            The calibration, or the path of its JSON file (archived byte for byte).
        label : str, optional
            A name for display, stored with a new record.

        Returns
        -------
        Calibration
            The new record, or the one already holding the same bytes.

        Raises
        ------
        bctscan.errors.InputError
            The file cannot be read or is not a valid calibration.
        bctscan.errors.StoreError
            Nobody is logged in, the operator may not create records, or the archive
            cannot be written (a full disk, say).
        """
        op = self._require("add calibrations", "create")
        cal, data = _calibration_bytes(calibration)
        sha = sha256_bytes(data)
        existing = self._tx(
            lambda s: s.scalar(select(CalibrationRow).where(CalibrationRow.sha256 == sha)),
            write=False,
        )
        if existing is not None:
            return self._calibration(existing)
        with self.archive.put("calibration") as put:
            put.is_referenced = self._is_referenced
            self._stage_calibration(put, data, sha)
            rec = self._tx(
                lambda s: self._calibration(self._calibration_row(s, sha, cal, label, op)),
                retry_integrity=True,
            )
            put.done()
        return rec

    def _stage_calibration(self, put: Put, data: bytes, sha: str) -> None:
        """Write a calibration file under ``put``'s staging folder and place it."""
        try:
            write_synced(put.stage / "cal" / "calibration.json", data)
        except OSError as exc:
            raise os_error(exc, "the calibration", self.archive.root) from None
        put.place(put.stage / "cal", "calibrations", sha)

    def _calibration_row(
        self, s: Session, sha: str, cal: StereoCalibration, label: str | None, op: Operator
    ) -> CalibrationRow:
        """The row of the calibration with checksum ``sha``, added (and audited) if new."""
        row = s.scalar(select(CalibrationRow).where(CalibrationRow.sha256 == sha))
        if row is None:
            row = CalibrationRow(
                id=_new_id(),
                sha256=sha,
                calib_id=cal.id,
                rms_px=float(cal.rms_px),
                label=label,
                created_at=utcnow(),
                created_by=op.id,
            )
            s.add(row)
            self._audit(s, "create", "calibration", row.id, sha256=sha)
        return row

    def calibrations(self, *, include_trashed: bool = False) -> list[Calibration]:
        """List the study's calibrations, oldest first.

        Parameters
        ----------
        include_trashed : bool, default False
            Also list calibrations in the trash.

        Returns
        -------
        list of Calibration
            The records, by creation time.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("list calibrations")

        def fn(s: Session):
            q = select(CalibrationRow).order_by(CalibrationRow.created_at)
            if not include_trashed:
                q = q.where(CalibrationRow.trashed_at.is_(None))
            return [self._calibration(r) for r in s.scalars(q)]

        return self._tx(fn, write=False)

    def load_calibration(self, calibration: Calibration | str) -> StereoCalibration:
        """Read a stored calibration back, after checking its checksum.

        Parameters
        ----------
        calibration : Calibration or str
            The stored record (or its id).

        Returns
        -------
        bctscan.calib.StereoCalibration
            The calibration, its source named ``calibration <id>``.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, the calibration is not in the study, or its file is missing
            or does not match its checksum.
        """
        from bctscan.calib._format import StereoCalibration

        self._require("read calibrations")
        row = self._tx(
            lambda s: self._get(s, CalibrationRow, calibration, "calibration"), write=False
        )
        rec = self._calibration(row)
        data = self._read_verified(rec.path, rec.sha256, f"calibration {rec.id}")
        return StereoCalibration.from_dict(json.loads(data), source=f"calibration {rec.id}")
