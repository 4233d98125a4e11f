"""Patients' identities: sealed with the identity key, readable by nurses and admins only.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit).
The identifying fields are stored only sealed (:mod:`bctscan.store._identity`), apart from
the patient, and every read is audited as a 'view'.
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
from bctscan.store._common import _id_of
from bctscan.store._models import (
    IdentityRow,
    PatientRow,
    StudyMeta,
    utcnow,
)
from bctscan.store._records import (
    Identity,
    Patient,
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


class IdentitiesMixin(StudyBase):
    """The identities of a :class:`~bctscan.store.Study`'s patients."""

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
