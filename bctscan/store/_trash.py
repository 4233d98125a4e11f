"""The study's trash: patients, visits, captures, results and calibrations hidden, not lost.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit).
Trashing is recorded as a 'delete' and reversed by :meth:`TrashMixin.restore`; files stay.
"""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan.errors import InputError
from bctscan.store._base import StudyBase
from bctscan.store._models import (
    CalibrationRow,
    CaptureRow,
    PatientRow,
    ReconstructionRow,
    VisitRow,
    utcnow,
)
from bctscan.store._records import (
    Calibration,
    Capture,
    Patient,
    StoredReconstruction,
    Visit,
)

#: What can be moved to the trash and restored.
Trashable = Patient | Visit | Capture | StoredReconstruction | Calibration


#: The tables whose rows go to the trash.
_TrashRow = PatientRow | VisitRow | CaptureRow | ReconstructionRow | CalibrationRow


class TrashMixin(StudyBase):
    """The trash of a :class:`~bctscan.store.Study`."""

    # ------------------------------------------------------------------ trash --------
    _TRASHABLE: dict[type, tuple[type[_TrashRow], str]] = {
        Patient: (PatientRow, "patient"),
        Visit: (VisitRow, "visit"),
        Capture: (CaptureRow, "capture"),
        StoredReconstruction: (ReconstructionRow, "reconstruction"),
        Calibration: (CalibrationRow, "calibration"),
    }
    _BY_NAME: dict[str, type[_TrashRow]] = {name: model for model, name in _TRASHABLE.values()}

    def _resolve(self, item: object, kind: str | None) -> tuple[type[_TrashRow], str]:
        if kind is not None:
            if kind not in self._BY_NAME:
                raise InputError(f"cannot trash a {kind!r}; use one of {', '.join(self._BY_NAME)}")
            return self._BY_NAME[kind], kind
        if type(item) not in self._TRASHABLE:
            raise InputError(
                f"cannot trash {item!r}: "
                "give a Patient, Visit, Capture, StoredReconstruction or Calibration"
            )
        return self._TRASHABLE[type(item)]

    def trash(self, item: Trashable | str, *, kind: str | None = None) -> None:
        """Move a patient, visit, capture, reconstruction or calibration to the trash.

        It disappears from listings, its files stay, :meth:`restore` brings it back.
        Recorded as 'delete' in the audit log; trashing an item already in the trash
        changes nothing.

        Parameters
        ----------
        item : Patient, Visit, Capture, StoredReconstruction, Calibration or str
            The record, or its id with ``kind``.
        kind : {"patient", "visit", "capture", "reconstruction", "calibration"}, optional
            What ``item`` is, when it is an id.

        Raises
        ------
        bctscan.errors.InputError
            An unknown ``kind``, or an id without one.
        bctscan.errors.StoreError
            Nobody is logged in, the operator may not trash this kind, or the item is not
            in the study.
        """
        self._set_trashed(item, kind, True)

    def restore(self, item: Trashable | str, *, kind: str | None = None) -> None:
        """Take an item out of the trash (recorded as 'restore').

        Parameters
        ----------
        item : Patient, Visit, Capture, StoredReconstruction, Calibration or str
            The record, or its id with ``kind``.
        kind : {"patient", "visit", "capture", "reconstruction", "calibration"}, optional
            What ``item`` is, when it is an id.

        Raises
        ------
        bctscan.errors.InputError
            An unknown ``kind``, or an id without one.
        bctscan.errors.StoreError
            As :meth:`trash`.
        """
        self._set_trashed(item, kind, False)

    def _set_trashed(self, item: Trashable | str, kind: str | None, trashed: bool) -> None:
        model, name = self._resolve(item, kind)
        verb = "delete" if trashed else "restore"
        op = self._require(
            f"{verb} {name}s", "trash-result" if name == "reconstruction" else "trash"
        )

        def fn(s: Session):
            row = self._get(s, model, item, name, for_update=True)
            if (row.trashed_at is not None) == trashed:
                return
            row.trashed_at = utcnow() if trashed else None
            row.trashed_by = op.id if trashed else None
            self._audit(s, verb, name, row.id)

        self._tx(fn)

    def trashed(self) -> list[Trashable]:
        """List everything in the trash.

        Returns
        -------
        list
            The trashed patients, then visits, captures, reconstructions and calibrations
            (their record types).

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("list the trash")

        def fn(s: Session) -> list[Trashable]:
            out: list[Trashable] = [
                self._patient(r)
                for r in s.scalars(select(PatientRow).where(PatientRow.trashed_at.is_not(None)))
            ]
            out += [
                self._visit(r)
                for r in s.scalars(select(VisitRow).where(VisitRow.trashed_at.is_not(None)))
            ]
            out += [
                self._capture(s, r)
                for r in s.scalars(select(CaptureRow).where(CaptureRow.trashed_at.is_not(None)))
            ]
            out += [
                self._recon(r)
                for r in s.scalars(
                    select(ReconstructionRow).where(ReconstructionRow.trashed_at.is_not(None))
                )
            ]
            out += [
                self._calibration(r)
                for r in s.scalars(
                    select(CalibrationRow).where(CalibrationRow.trashed_at.is_not(None))
                )
            ]
            return out

        return self._tx(fn, write=False)
