"""Landmarks kept with a visit: the positions used for its measures, who placed them and when.

A visit has at most one current landmark set (for its newest reconstruction); saving again
replaces it, and every save is an audit event (``update`` of the visit, with the names moved
by hand and who moved them), so the history of who placed what stays in the audit log.

The set is a ``landmark_set`` row (the surface its positions are on, who saved it and when,
the rest of its document: schema, units, the body frame) and one ``landmark`` row per point:
x, y, z in mm in the reconstruction's frame, ``auto`` or ``manual``, a confidence, who placed
it and when; the midline plane is its point plus its normal (revision 0005; before, the
whole document was JSON in ``study_meta``). Callers see the document they saved: the format
of :meth:`bctscan.assess.Landmarks.as_dict`, plus ``placed_by``, ``placed_at`` and
``reconstruction_id``.
"""

from __future__ import annotations

import datetime as _dt
import math
from typing import Any

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from bctscan.errors import InputError, StoreError
from bctscan.store._base import StudyBase
from bctscan.store._common import _id_of
from bctscan.store._models import (
    LandmarkRow,
    LandmarkSetRow,
    OperatorRow,
    ReconstructionRow,
    VisitRow,
    utcnow,
)
from bctscan.store._records import utc

#: The landmark stored as a plane (its point and unit normal), not as a point.
PLANE = "midline"
METHODS = ("auto", "manual")
_NAME_CHARS = 32  # the ``landmark.name`` column


def save_visit_landmarks(
    study: StudyBase, visit: object, landmarks: dict, *, reconstruction: object = None
) -> dict:
    """Store a visit's landmarks (replacing the visit's earlier set) with who placed them.

    Parameters
    ----------
    study : Study
        Logged in as a nurse, researcher or admin.
    visit : Visit or str
        The visit, or its id.
    landmarks : dict
        :meth:`Landmarks.as_dict` (positions in mm in the reconstruction's frame, each with
        its ``source``: ``"auto"`` or ``"manual"``).
    reconstruction : StoredReconstruction or str, optional
        The surface the positions belong to.

    Returns
    -------
    dict
        The stored record: ``landmarks``, ``placed_by`` (user name), ``placed_at`` (ISO UTC),
        ``reconstruction_id``.

    Raises
    ------
    bctscan.errors.InputError
        ``landmarks`` is not a landmark set (a position that is not three finite numbers,
        a source that is neither auto nor manual, ...).
    bctscan.errors.StoreError
        Not allowed, or the visit or reconstruction is not in the study.
    """
    op = study._require("save landmarks", "create")
    rid = None if reconstruction is None else _id_of(reconstruction)
    doc = landmark_record(landmarks, op.username, rid)

    def fn(s: Session) -> dict:
        row = study._get(s, VisitRow, visit, "visit")
        write_landmarks(study, s, row.id, doc, op.id)
        return doc

    return study._tx(fn)


def landmark_record(landmarks: dict, username: str, reconstruction_id: str | None) -> dict:
    """The record stored for a visit's landmarks, placed now by ``username``.

    Parameters
    ----------
    landmarks : dict
        :meth:`Landmarks.as_dict`.
    username : str
        Who placed them (the operator logged in).
    reconstruction_id : str or None
        The surface the positions belong to.

    Returns
    -------
    dict
        ``landmarks``, ``placed_by``, ``placed_at`` (ISO UTC), ``reconstruction_id``.

    Raises
    ------
    bctscan.errors.InputError
        ``landmarks`` is not the dict :meth:`Landmarks.as_dict` gives.
    """
    _rows(landmarks, visit_id="", placed_by=None, placed_at=utcnow())  # refuses a bad set
    return {
        "landmarks": landmarks,
        "placed_by": username,
        "placed_at": utcnow().isoformat(),
        "reconstruction_id": reconstruction_id,
    }


def _xyz(v: Any, what: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(c) for c in v)
    except (TypeError, ValueError):
        raise InputError(f"landmark {what} must be three numbers (mm), not {v!r}") from None
    if not all(math.isfinite(c) for c in (x, y, z)):
        raise InputError(f"landmark {what} must be three finite numbers (mm), not {v!r}")
    return x, y, z


def _method(entry: dict, what: str) -> str:
    method = entry.get("source", "auto")
    if method not in METHODS:
        raise InputError(f"landmark {what}: source {method!r} is neither 'auto' nor 'manual'")
    return str(method)


def _confidence(entry: dict, what: str) -> float | None:
    c = entry.get("confidence")
    if c is None:
        return None
    try:
        return float(c)
    except (TypeError, ValueError):
        raise InputError(f"landmark {what}: confidence {c!r} is not a number") from None


def _rows(
    landmarks: object, *, visit_id: str, placed_by: int | None, placed_at: _dt.datetime
) -> tuple[LandmarkSetRow, list[LandmarkRow]]:
    """The rows of a landmark document (:meth:`Landmarks.as_dict`); InputError if it is none."""
    if (
        not isinstance(landmarks, dict)
        or not isinstance(landmarks.get("landmarks"), dict)
        or not isinstance(landmarks.get(PLANE, {}), dict)
    ):
        raise InputError("landmarks must be the dict Landmarks.as_dict() gives")
    extra = {k: v for k, v in landmarks.items() if k not in ("landmarks", PLANE)}
    who = {"visit_id": visit_id, "placed_by": placed_by, "placed_at": placed_at}
    rows = []
    for name, entry in landmarks["landmarks"].items():
        if not isinstance(name, str) or not 0 < len(name) <= _NAME_CHARS or name == PLANE:
            raise InputError(f"landmark name {name!r} must be 1-{_NAME_CHARS} characters")
        if not isinstance(entry, dict):
            raise InputError(f"landmark {name} must be a dict with its position_mm")
        x, y, z = _xyz(entry.get("position_mm"), name)
        rows.append(
            LandmarkRow(
                name=name,
                x_mm=x,
                y_mm=y,
                z_mm=z,
                method=_method(entry, name),
                confidence=_confidence(entry, name),
                **who,
            )
        )
    if PLANE in landmarks:
        plane = landmarks[PLANE]
        x, y, z = _xyz(plane.get("point_mm"), f"{PLANE} point")
        nx, ny, nz = _xyz(plane.get("normal"), f"{PLANE} normal")
        rows.append(
            LandmarkRow(
                name=PLANE,
                x_mm=x,
                y_mm=y,
                z_mm=z,
                normal_x=nx,
                normal_y=ny,
                normal_z=nz,
                method=_method(plane, PLANE),
                confidence=_confidence(plane, PLANE),
                **who,
            )
        )
    return LandmarkSetRow(extra=extra, **who), rows


def write_landmarks(
    study: StudyBase, s: Session, visit_id: str, doc: dict, placed_by: int | None
) -> None:
    """Store a landmark record (:func:`landmark_record`) as the visit's set, in ``s``; audited.

    Parameters
    ----------
    study : StudyBase
        The study (for its audit log).
    s : Session
        The transaction to write in (the caller commits it).
    visit_id : str
        The visit's id (it exists).
    doc : dict
        The record.
    placed_by : int or None
        The operator's id (who placed them).

    Raises
    ------
    bctscan.errors.StoreError
        The record's reconstruction is not in the study.
    """
    rid = doc["reconstruction_id"]
    if rid is not None and s.get(ReconstructionRow, rid) is None:
        raise StoreError(f"reconstruction {rid} is not in study {study.location}")
    placed_at = _dt.datetime.fromisoformat(doc["placed_at"])
    landmark_set, rows = _rows(
        doc["landmarks"], visit_id=visit_id, placed_by=placed_by, placed_at=placed_at
    )
    landmark_set.reconstruction_id = rid
    s.execute(delete(LandmarkRow).where(LandmarkRow.visit_id == visit_id))
    s.execute(delete(LandmarkSetRow).where(LandmarkSetRow.visit_id == visit_id))
    s.add(landmark_set)
    s.flush()  # the set before its rows (their foreign key)
    s.add_all(rows)
    manual = sorted(r.name for r in rows if r.method == "manual" and r.name != PLANE)
    study._audit(
        s, "update", "visit", visit_id, landmarks="saved", manual=manual, reconstruction=rid
    )


def read_landmarks(s: Session, visit_id: str) -> dict[str, Any] | None:
    """The visit's stored landmark record, as :func:`landmark_record` made it, or None.

    Parameters
    ----------
    s : Session
        A session on the study's database.
    visit_id : str
        The visit's id.

    Returns
    -------
    dict or None
        ``landmarks`` (the document as saved), ``placed_by``, ``placed_at``,
        ``reconstruction_id``; None when the visit has no landmarks.
    """
    landmark_set = s.get(LandmarkSetRow, visit_id)
    if landmark_set is None:
        return None
    doc: dict[str, Any] = dict(landmark_set.extra or {})
    doc["landmarks"] = {}
    q = select(LandmarkRow).where(LandmarkRow.visit_id == visit_id).order_by(LandmarkRow.name)
    for r in s.scalars(q):
        if r.normal_x is None or r.normal_y is None or r.normal_z is None:
            doc["landmarks"][r.name] = {
                "position_mm": [r.x_mm, r.y_mm, r.z_mm],
                "confidence": r.confidence,
                "source": r.method,
            }
        else:
            doc[r.name] = {
                "point_mm": [r.x_mm, r.y_mm, r.z_mm],
                "normal": [r.normal_x, r.normal_y, r.normal_z],
                "confidence": r.confidence,
                "source": r.method,
            }
    placed_by = (
        s.scalar(select(OperatorRow.username).where(OperatorRow.id == landmark_set.placed_by))
        if landmark_set.placed_by is not None
        else None
    )
    return {
        "landmarks": doc,
        "placed_by": placed_by,
        "placed_at": utc(landmark_set.placed_at).astimezone(_dt.UTC).isoformat(),
        "reconstruction_id": landmark_set.reconstruction_id,
    }


def visit_landmarks(study: StudyBase, visit: object) -> dict[str, Any] | None:
    """The visit's stored landmark record (see :func:`save_visit_landmarks`).

    Parameters
    ----------
    study : Study
        The open study (the operator must be allowed to read landmarks).
    visit : Visit or str
        The visit, or its id.

    Returns
    -------
    dict or None
        The record as saved, or None if none was saved for this visit.

    Raises
    ------
    bctscan.errors.StoreError
        Nobody is logged in, or the visit is not in the study.
    """
    study._require("read landmarks")

    def fn(s: Session) -> dict[str, Any] | None:
        return read_landmarks(s, study._get(s, VisitRow, visit, "visit").id)

    return study._tx(fn, write=False)


class LandmarksMixin(StudyBase):
    """``Study.save_visit_landmarks`` / ``Study.visit_landmarks``."""

    def save_visit_landmarks(
        self, visit: object, landmarks: dict, *, reconstruction: object = None
    ) -> dict:
        """Save the visit's landmarks: :func:`save_visit_landmarks` on this study.

        Parameters
        ----------
        visit : Visit or str
            The visit, or its id.
        landmarks : dict
            :meth:`Landmarks.as_dict` (positions in mm in the reconstruction's frame).
        reconstruction : StoredReconstruction or str, optional
            The surface the positions belong to.

        Returns
        -------
        dict
            The stored record (see :func:`save_visit_landmarks`).
        """
        return save_visit_landmarks(self, visit, landmarks, reconstruction=reconstruction)

    def visit_landmarks(self, visit: object) -> dict[str, Any] | None:
        """The visit's landmark record: :func:`visit_landmarks` on this study.

        Parameters
        ----------
        visit : Visit or str
            The visit, or its id.

        Returns
        -------
        dict or None
            The record, or None if none was saved.
        """
        return visit_landmarks(self, visit)
