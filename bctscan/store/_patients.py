"""Study patients and visits: pseudonymous study IDs and the visits of each patient.

Part of :class:`bctscan.store.Study` (a mixin on the identities it seals for a new patient).
It uses the study's transactions and audit.
"""

from __future__ import annotations

import datetime as _dt

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan.errors import (
    InputError,
    StoreError,
)
from bctscan.store._common import CAN, _id_of, _new_id, check_study_id
from bctscan.store._identities import IdentitiesMixin, _sealed_row
from bctscan.store._models import (
    VISIT_KINDS,
    PatientRow,
    VisitRow,
    utcnow,
)
from bctscan.store._records import (
    Identity,
    Patient,
    Visit,
)


class PatientsMixin(IdentitiesMixin):
    """The patients, identities and visits of a :class:`~bctscan.store.Study`."""

    # ------------------------------------------------------------------ patients -----
    def find_patient(self, study_id: str) -> Patient | None:
        """Look up the patient with this pseudonymous study ID (trashed ones too).

        Parameters
        ----------
        study_id : str
            The study ID.

        Returns
        -------
        Patient or None
            The patient, or None when no patient has this study ID.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("look up patients")

        def find(s: Session) -> Patient | None:
            r = s.scalar(select(PatientRow).where(PatientRow.study_id == study_id))
            return self._patient(r) if r else None

        return self._tx(find, write=False)

    def patient(self, patient_id: str) -> Patient:
        """Look up a patient by the internal id (not the study ID).

        Parameters
        ----------
        patient_id : str
            The patient's id.

        Returns
        -------
        Patient
            The patient (trashed or not).

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or no patient has this id.
        """
        self._require("look up patients")
        return self._tx(
            lambda s: self._patient(self._get(s, PatientRow, patient_id, "patient")), write=False
        )

    def find_or_create_patient(self, study_id: str, identity: Identity | None = None) -> Patient:
        """Return the patient with this study ID, created if new.

        A new patient gets ``identity`` if given (needs a nurse or admin); for an existing
        patient ``identity`` is ignored, use :meth:`set_identity`. A patient in the trash is
        returned as it is (``.trashed``): restore it before adding visits. Safe against two
        writers creating one ID at once.

        Parameters
        ----------
        study_id : str
            The pseudonymous study ID: 1-64 letters, digits or ``. _ -`` starting with a
            letter or digit, never a name (:data:`bctscan.store.STUDY_ID_RE`).
        identity : Identity, optional
            Identifying fields of a new patient, sealed with the identity key.

        Returns
        -------
        Patient
            The existing or new patient.

        Raises
        ------
        bctscan.errors.InputError
            A malformed study ID, or ``identity`` is not an `Identity`.
        bctscan.errors.StoreError
            Nobody is logged in or the operator may not create records; with ``identity``,
            the operator is not a nurse or admin, or the identity is locked.
        """
        op = self._require("add patients", "create")
        check_study_id(study_id)
        if identity is not None and op.role not in CAN["identity"]:
            raise StoreError(
                f"operator {op.username} ({op.role}) may not record identifying fields"
            )

        key = (
            self._identity_key("record identifying fields", create=True)
            if identity is not None
            else None
        )

        def fn(s: Session) -> Patient:
            row = s.scalar(select(PatientRow).where(PatientRow.study_id == study_id))
            if row is not None:
                return self._patient(row)
            row = PatientRow(id=_new_id(), study_id=study_id, created_at=utcnow(), created_by=op.id)
            s.add(row)
            s.flush()
            if identity is not None and key is not None:
                s.add(_sealed_row(key, row.id, identity))
            self._audit(s, "create", "patient", row.id, study_id=study_id)
            return self._patient(row)

        return self._tx(fn, retry_integrity=True)

    def patients(self, *, include_trashed: bool = False) -> list[Patient]:
        """List all patients, by study ID.

        Parameters
        ----------
        include_trashed : bool, default False
            Also list patients in the trash.

        Returns
        -------
        list of Patient
            The patients, sorted by study ID.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("list patients")

        def fn(s: Session):
            q = select(PatientRow).order_by(PatientRow.study_id)
            if not include_trashed:
                q = q.where(PatientRow.trashed_at.is_(None))
            return [self._patient(r) for r in s.scalars(q)]

        return self._tx(fn, write=False)

    # ------------------------------------------------------------------ visits -------
    def add_visit(
        self,
        patient: Patient | str,
        kind: str,
        date: _dt.date | str | None = None,
        *,
        notes: str | None = None,
    ) -> Visit:
        """Add a visit to a patient; audited.

        Parameters
        ----------
        patient : Patient or str
            The patient (or their id); not in the trash.
        kind : {"pre-op", "post-op", "follow-up"}
            The kind of visit.
        date : datetime.date or str, optional
            The visit's date, or an ISO date (``"2026-03-31"``); default today.
        notes : str, optional
            Free-text notes (no identifying fields).

        Returns
        -------
        Visit
            The new visit.

        Raises
        ------
        bctscan.errors.InputError
            An unknown kind, or a date that is not a date.
        bctscan.errors.StoreError
            Nobody is logged in or the operator may not create records; the patient is not
            in the study or is in the trash.
        """
        op = self._require("add visits", "create")
        if kind not in VISIT_KINDS:
            raise InputError(f"visit kind {kind!r} is not one of {', '.join(VISIT_KINDS)}")
        if date is None:
            date = _dt.date.today()
        elif isinstance(date, str):
            try:
                date = _dt.date.fromisoformat(date)
            except ValueError:
                raise InputError(f"visit date {date!r} is not a date like 2026-03-31") from None

        def fn(s: Session):
            p = self._get(s, PatientRow, patient, "patient")
            if p.trashed_at is not None:
                raise StoreError(f"patient {p.study_id} is in the trash; restore it first")
            row = VisitRow(
                id=_new_id(),
                patient_id=p.id,
                kind=kind,
                date=date,
                notes=notes,
                created_at=utcnow(),
                created_by=op.id,
            )
            s.add(row)
            self._audit(s, "create", "visit", row.id, patient=p.id, kind=kind)
            return self._visit(row)

        return self._tx(fn)

    def visit(self, visit_id: str) -> Visit:
        """Look up a visit by id.

        Parameters
        ----------
        visit_id : str
            The visit's id.

        Returns
        -------
        Visit
            The visit (trashed or not).

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or no visit has this id.
        """
        self._require("look up visits")
        return self._tx(
            lambda s: self._visit(self._get(s, VisitRow, visit_id, "visit")), write=False
        )

    def visits(self, patient: Patient | str, *, include_trashed: bool = False) -> list[Visit]:
        """List a patient's visits, oldest first.

        Parameters
        ----------
        patient : Patient or str
            The patient (or their id).
        include_trashed : bool, default False
            Also list visits in the trash.

        Returns
        -------
        list of Visit
            The visits by date, then creation time; empty for an unknown patient.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in.
        """
        self._require("list visits")

        def fn(s: Session):
            q = (
                select(VisitRow)
                .where(VisitRow.patient_id == _id_of(patient))
                .order_by(VisitRow.date, VisitRow.created_at)
            )
            if not include_trashed:
                q = q.where(VisitRow.trashed_at.is_(None))
            return [self._visit(r) for r in s.scalars(q)]

        return self._tx(fn, write=False)
