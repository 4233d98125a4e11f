"""Study patients and visits: pseudonymous study ids, sealed identities, visits.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan.errors import (
    InputError,
    StoreError,
)
from bctscan.store import _identity as _idkey
from bctscan.store._base import StudyBase
from bctscan.store._common import CAN, _id_of, _new_id, check_study_id
from bctscan.store._models import (
    VISIT_KINDS,
    IdentityRow,
    PatientRow,
    StudyMeta,
    VisitRow,
    utcnow,
)
from bctscan.store._records import (
    Identity,
    Patient,
    Visit,
    utc,
)


def _sealed_row(key: bytes, pid: str, ident: Identity) -> IdentityRow:
    """The database row of one patient's identity: only its sealed form is stored."""
    if not isinstance(ident, Identity):
        raise InputError(
            "identity must be an Identity(name=..., birth_date=..., hospital_number=...), "
            f"not {ident!r}"
        )
    return IdentityRow(
        patient_id=pid,
        sealed=_idkey.seal(key, pid, ident.name, ident.birth_date, ident.hospital_number),
        key_id=_idkey.key_id(key),
        updated_at=utcnow(),
    )


class PatientsMixin(StudyBase):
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

    def _identity_key(self, what: str, *, create: bool = False) -> bytes:
        """The identity key, for a nurse or admin only (see :mod:`bctscan.store._identity`).

        ``create``: make the key file if this study has never had a key and none exists.

        Raises
        ------
        StoreError
            Not allowed, or "identity locked" (no key here, or not this study's key).
        """
        self._require(what, "identity")

        def recorded_key(s: Session) -> str | None:
            r = s.get(StudyMeta, _idkey.META_KEY)
            return r.value if r else None

        recorded = self._tx(recorded_key, write=False)
        key = _idkey.load_key()
        if key is None:
            if recorded is not None or not create:
                raise _idkey.locked_error()
            key = _idkey.create_key()
        kid = _idkey.key_id(key)
        if recorded is None:

            def record(s: Session) -> str:
                row = s.get(StudyMeta, _idkey.META_KEY)
                if row is None:
                    s.add(StudyMeta(key=_idkey.META_KEY, value=kid))
                    return kid
                return row.value

            recorded = self._tx(record, retry_integrity=True)
        if recorded != kid:
            raise StoreError(
                f"identity locked: the key file {_idkey.key_path()} is not this study's "
                f"identity key; set ${_idkey.KEY_ENV} to the study's key file"
            )
        return key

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

    def identity(self, patient: Patient | str) -> Identity:
        """Read the identifying fields (nurse/admin only; recorded as a 'view' in the audit log).

        Parameters
        ----------
        patient : Patient or str
            The patient (or their id).

        Returns
        -------
        Identity
            Name, birth date and hospital number; all None when none was recorded.

        Raises
        ------
        StoreError
            Not a nurse or admin; or "identity locked: the key file ... is not available"
            when the identity key is not on this machine (everything else still works);
            or the patient is not in the study.
        """
        key = self._identity_key("see identifying fields")

        def fn(s: Session):
            pid = self._get(s, PatientRow, patient, "patient").id
            row = s.get(IdentityRow, pid)
            self._audit(s, "view", "identity", pid)
            return (pid, row.sealed) if row else (pid, None)

        pid, sealed = self._tx(fn)
        return Identity(*_idkey.unseal(key, pid, sealed)) if sealed else Identity()

    def set_identity(self, patient: Patient | str, identity: Identity) -> None:
        """Record or replace the identifying fields (nurse/admin only); audited.

        The fields are sealed with the identity key, made here if the study never had one.

        Parameters
        ----------
        patient : Patient or str
            The patient (or their id).
        identity : Identity
            The new identifying fields; they replace all the old ones.

        Raises
        ------
        bctscan.errors.InputError
            ``identity`` is not an `Identity`.
        bctscan.errors.StoreError
            As :meth:`identity`.
        """
        key = self._identity_key("record identifying fields", create=True)

        def fn(s: Session):
            pid = self._get(s, PatientRow, patient, "patient", for_update=True).id
            row = s.get(IdentityRow, pid)
            if row is not None:
                s.delete(row)
                s.flush()
            s.add(_sealed_row(key, pid, identity))
            self._audit(s, "update", "identity", pid)

        self._tx(fn)

    def identities_for_export(self, patients: Iterable[Patient | str]) -> list[dict]:
        """Give the identifying fields of ``patients`` as plain JSON values (admin only).

        For an identified export that another study (with its own identity key) can import.

        Parameters
        ----------
        patients : iterable of Patient or str
            The patients (or their ids); those without an identity are left out.

        Returns
        -------
        list of dict
            ``{"patient_id", "name", "birth_date" (ISO date or None), "hospital_number",
            "updated_at" (ISO time)}`` for each patient that has an identity.

        Raises
        ------
        StoreError
            Not an admin, or identity locked (no key here).
        """
        self._require("export identifying fields", "export-identified")
        key = self._identity_key("export identifying fields")
        ids = [_id_of(p) for p in patients]
        rows = self._tx(
            lambda s: [
                (r.patient_id, r.sealed, r.updated_at)
                for r in s.scalars(
                    select(IdentityRow)
                    .where(IdentityRow.patient_id.in_(ids))
                    .order_by(IdentityRow.patient_id)
                )
            ],
            write=False,
        )
        out = []
        for pid, sealed, updated in rows:
            name, birth, mrn = _idkey.unseal(key, pid, sealed)
            out.append(
                {
                    "patient_id": pid,
                    "name": name,
                    "birth_date": birth.isoformat() if birth else None,
                    "hospital_number": mrn,
                    "updated_at": utc(updated).isoformat() if updated else None,
                }
            )
        return out

    def identity_rows_for_import(self, items: Iterable[dict]) -> list[IdentityRow]:
        """Make database rows, sealed with this study's key, for identities an import brings.

        Admin only. The caller adds them in its transaction.

        Parameters
        ----------
        items : iterable of dict
            The plain form of :meth:`identities_for_export`, or rows already sealed with
            this study's key (``"patient_id"``, ``"sealed"``, ``"key_id"``,
            ``"updated_at"``).

        Returns
        -------
        list of IdentityRow
            One row per item, not yet added to any session.

        Raises
        ------
        StoreError
            Not an admin; identity locked; rows sealed with another study's key (or
            altered); or a birth date that is not a date.
        """
        self._require("import identifying fields", "import")
        key = self._identity_key("import identifying fields", create=True)
        kid = _idkey.key_id(key)
        out = []
        for d in items:
            pid = d["patient_id"]
            updated = (
                _dt.datetime.fromisoformat(d["updated_at"]) if d.get("updated_at") else utcnow()
            )
            if "sealed" in d:
                if d.get("key_id") != kid:
                    raise StoreError(
                        f"the identity of patient {pid} is sealed with another study's identity "
                        f"key; export it again as plain identified fields, or give this study "
                        f"that key; nothing was imported"
                    )
                _idkey.unseal(key, pid, d["sealed"])  # refuses an altered one
                out.append(
                    IdentityRow(patient_id=pid, sealed=d["sealed"], key_id=kid, updated_at=updated)
                )
                continue
            birth = d.get("birth_date")
            try:
                birth = _dt.date.fromisoformat(birth) if birth else None
            except (TypeError, ValueError):
                raise StoreError(
                    f"the identity of patient {pid} has a birth date {birth!r} that is not a "
                    f"date; nothing was imported"
                ) from None
            row = _sealed_row(key, pid, Identity(d.get("name"), birth, d.get("hospital_number")))
            row.updated_at = updated
            out.append(row)
        return out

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
