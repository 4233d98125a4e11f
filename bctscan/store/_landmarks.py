"""Landmarks kept with a visit: the positions used for its measures, who placed them and when.

A visit has at most one current landmark set (for its newest reconstruction); saving again
replaces it, and every save is an audit event (``update`` of the visit, with the names moved
by hand and who moved them), so the history of who placed what stays in the audit log.
The set is kept in the study's key/value table (``study_meta``, key ``landmarks:<visit id>``)
as JSON in the format of :meth:`bctscan.assess.Landmarks.as_dict`, plus ``placed_by``,
``placed_at`` and ``reconstruction_id``: no schema change.
"""

from __future__ import annotations

import json
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from bctscan.errors import InputError
from bctscan.store._base import StudyBase
from bctscan.store._models import StudyMeta, VisitRow, utcnow

_PREFIX = "landmarks:"


def _key(visit_id: str) -> str:
    return f"{_PREFIX}{visit_id}"


def save_visit_landmarks(study, visit, landmarks: dict, *, reconstruction=None) -> dict:
    """Store a visit's landmarks (replacing the visit's earlier set) with who placed them.

    Parameters
    ----------
    study : Study
        Logged in as a nurse, researcher or admin.
    visit : Visit or str
    landmarks : dict
        :meth:`Landmarks.as_dict` (positions in mm in the reconstruction's frame, each with
        its ``source``: ``"auto"`` or ``"manual"``).
    reconstruction : Reconstruction or str, optional
        The surface the positions belong to.

    Returns
    -------
    dict
        The stored record: ``landmarks``, ``placed_by`` (user name), ``placed_at`` (ISO UTC),
        ``reconstruction_id``.
    """
    op = study._require("save landmarks", "create")
    rid = (
        reconstruction
        if isinstance(reconstruction, str) or reconstruction is None
        else reconstruction.id
    )
    doc = landmark_record(landmarks, op.username, rid)

    def fn(s: Session) -> dict:
        row = study._get(s, VisitRow, visit, "visit")
        write_landmarks(study, s, row.id, doc)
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
    if not isinstance(landmarks, dict) or "landmarks" not in landmarks:
        raise InputError("landmarks must be the dict Landmarks.as_dict() gives")
    return {
        "landmarks": landmarks,
        "placed_by": username,
        "placed_at": utcnow().isoformat(),
        "reconstruction_id": reconstruction_id,
    }


def write_landmarks(study: StudyBase, s: Session, visit_id: str, doc: dict) -> None:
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
    """
    manual = sorted(
        k
        for k, v in doc["landmarks"].get("landmarks", {}).items()
        if isinstance(v, dict) and v.get("source") == "manual"
    )
    key = _key(visit_id)
    text = json.dumps(doc, sort_keys=True)
    meta = s.get(StudyMeta, key)
    if meta is None:
        s.add(StudyMeta(key=key, value=text))
    else:
        meta.value = text
    study._audit(
        s,
        "update",
        "visit",
        visit_id,
        landmarks="saved",
        manual=manual,
        reconstruction=doc["reconstruction_id"],
    )


def visit_landmarks(study, visit) -> dict[str, Any] | None:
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
    """
    study._require("read landmarks")

    def fn(s: Session):
        row = study._get(s, VisitRow, visit, "visit")
        meta = s.scalar(select(StudyMeta).where(StudyMeta.key == _key(row.id)))
        return None if meta is None else json.loads(meta.value)

    return study._tx(fn, write=False)


class LandmarksMixin(StudyBase):
    """``Study.save_visit_landmarks`` / ``Study.visit_landmarks``.

    Once :class:`Study` lists this mixin among its bases (the functions above work on any
    Study meanwhile).
    """

    def save_visit_landmarks(self, visit, landmarks: dict, *, reconstruction=None) -> dict:
        """Save the visit's landmarks: :func:`save_visit_landmarks` on this study.

        Parameters
        ----------
        visit : Visit or str
            The visit, or its id.
        landmarks : dict
            :meth:`Landmarks.as_dict` (positions in mm in the reconstruction's frame).
        reconstruction : Reconstruction or str, optional
            The surface the positions belong to.

        Returns
        -------
        dict
            The stored record (see :func:`save_visit_landmarks`).
        """
        return save_visit_landmarks(self, visit, landmarks, reconstruction=reconstruction)

    def visit_landmarks(self, visit) -> dict | None:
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
