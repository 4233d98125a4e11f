"""The app's view of the study store (:mod:`bctscan.store`), in the terms the screens use.

Qt-free and thread-safe (the store runs each call as its own transaction), so the slow parts
(saving a capture: fsync + checksums) run in workers.
"""

from __future__ import annotations

import datetime as _dt
import io
import logging
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger("bctscan_ui.study")

KIND_LABELS = {"pre-op": "Pre-op", "post-op": "Post-op", "follow-up": "Follow-up"}


@dataclass(frozen=True)
class VisitInfo:
    """A visit as the visit list shows it.

    Attributes
    ----------
    id, kind : str
        The visit's ID and kind (``"pre-op"``, ``"post-op"``, ``"follow-up"``).
    date : str
        ISO date.
    captures : int
        How many captures it has.
    record : bctscan.store.Visit
        The store's record.
    operator : str or None
        Who took its newest capture.
    capture, result : bctscan.store.Capture, bctscan.store.StoredReconstruction, or None
        Its result and the capture it was made from (:func:`newest_result`).
    """

    id: str
    kind: str
    date: str  # ISO
    captures: int
    record: object
    operator: str | None = None
    capture: object = None
    result: object = None

    @property
    def label(self) -> str:
        n = f" · {self.captures} scan{'s' if self.captures != 1 else ''}" if self.captures else ""
        return f"{KIND_LABELS.get(self.kind, self.kind)} {self.date}{n}"


@dataclass(frozen=True)
class Saved:
    capture_id: str
    reconstruction_id: str
    capture_path: Path


def mesh_from_ply(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m: Any = trimesh.load(io.BytesIO(data), file_type="ply", process=False, force="mesh")
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int32)


def newest_result(study, visit) -> tuple[Any, Any] | None:
    """(capture, result) of a visit: :meth:`bctscan.store.Study.visit_result`.

    Parameters
    ----------
    study : bctscan.store.Study
        Logged in.
    visit : bctscan.store.Visit or str
        The visit.

    Returns
    -------
    (Capture, StoredReconstruction) or None
        None when no capture of the visit has a result.
    """
    return study.visit_result(visit)


def recon_ply_bytes(recon) -> bytes:
    """The PLY bytes of a reconstruction (:func:`bctscan.recon.ply_bytes`)."""
    try:
        from bctscan.recon import ply_bytes

        return ply_bytes(recon.vertices, recon.faces)
    except ImportError:
        pass
    with tempfile.TemporaryDirectory(prefix="bctscan-ply-") as d:
        p = Path(d) / "mesh.ply"
        recon.save_ply(p)
        return p.read_bytes()


class StudyAdapter:
    """Open with :meth:`open`; every method raises :class:`bctscan.errors.StoreError` on trouble."""

    def __init__(self, study) -> None:
        self.study = study

    @classmethod
    def open(cls, location: str = "", operator: str = "", *, create: bool = False) -> StudyAdapter:
        """Open the study at ``location`` (default: the user's study). A missing study is
        not created unless ``create``: it raises :class:`bctscan.errors.StudyNotFoundError`
        (``err.path``), for the first-run "create a new study here" question."""
        from bctscan.store import Study

        return cls(Study.open(location or None, create=create))

    @classmethod
    def create(cls, location: str = "") -> StudyAdapter:
        """Create a new study at ``location`` (the first-run dialog's answer); raises
        :class:`bctscan.errors.StudyExistsError` if one is already there."""
        from bctscan.store import Study

        return cls(Study.create(location or None))

    @property
    def location(self) -> str:
        return getattr(self.study, "_display", str(self.study))

    def close(self) -> None:
        self.study.close()

    # login -------------------------------------------------------------------------------
    @property
    def operator(self):
        return self.study.operator

    def has_operators(self) -> bool:
        return self.study.has_operators()

    def login(self, username: str, password: str):
        """Log in; raises :class:`bctscan.errors.LoginError` (wrong name or password),
        its subclasses ``LoginThrottledError`` (``retry_after_s``) and ``AccountLockedError``.
        Then the measures this workstation kept of results no longer in the study (a purged
        patient's) are deleted."""
        op = self.study.login(username, password)
        from .measures_cache import forget_gone_measures

        try:
            forget_gone_measures(self.study)
        except Exception as exc:  # noqa: BLE001 - a cache problem must not block the login
            log.warning("kept measures not checked: %s", exc)
        return op

    def logout(self) -> None:
        self.study.logout()

    def create_first_admin(self, username: str, password: str):
        """First start of a new study: create the admin account and log in as it."""
        self.study.add_operator(username, password, "admin")
        return self.study.login(username, password)

    # patients and visits -----------------------------------------------------------------
    def find_or_create_patient(self, study_id: str):
        """(Patient, created?)."""
        existing = self.study.find_patient(study_id)
        if existing is not None:
            if existing.trashed:
                from bctscan.errors import StoreError

                raise StoreError(f"patient {study_id} is in the trash; ask an admin to restore it")
            return existing, False
        return self.study.find_or_create_patient(study_id), True

    def visits(self, patient) -> list[VisitInfo]:
        """The patient's visits, oldest first, each with its newest capture's operator and its
        result (the visit history's rows)."""
        out = []
        for v in self.study.visits(patient):
            caps = self.study.captures(v)
            cap, rec = (newest_result(self.study, v) if caps else None) or (None, None)
            who = caps[-1].operator if caps else None
            out.append(VisitInfo(v.id, v.kind, v.date.isoformat(), len(caps), v, who, cap, rec))
        return out

    def create_visit(self, patient, kind: str, date: str) -> VisitInfo:
        v = self.study.add_visit(patient, kind, _dt.date.fromisoformat(date))
        return VisitInfo(v.id, v.kind, v.date.isoformat(), 0, v)

    # results -----------------------------------------------------------------------------
    def previous_surface(self, patient, visit):
        """(vertices, faces, label) of the newest accepted surface from an earlier visit, or None
        (:meth:`bctscan.store.Study.previous_surface`)."""
        current = visit.record if isinstance(visit, VisitInfo) else visit
        found = self.study.previous_surface(patient, current)
        if found is None:
            return None
        v, rec = found
        verts, faces = mesh_from_ply(self.study.mesh_bytes(rec))
        return verts, faces, f"{KIND_LABELS.get(v.kind, v.kind)} {v.date.isoformat()}"

    def save_result(
        self,
        patient,
        visit,
        capture_folder,
        qa: dict,
        recon,
        calibration_path: str,
        metrics: dict | None = None,
        landmarks: dict | None = None,
    ) -> Saved:
        """Archive the capture, its calibration, the accepted surface and the landmarks placed
        on it before Accept; safe when this returns.

        One store transaction (:meth:`bctscan.store.Study.accept_result`): pressing Accept
        again after a failure (a full disk, say) completes what is missing and returns the
        same records, never "this capture is already in the study"."""
        record = visit.record if isinstance(visit, VisitInfo) else visit
        saved = self.study.accept_result(
            record,
            Path(capture_folder.path),
            recon_ply_bytes(recon),
            recon,
            calibration=calibration_path or None,
            capture_qa=qa,
            metrics=metrics or None,
            landmarks=landmarks,
        )
        cap, rec = saved.capture, saved.reconstruction
        log.info("saved capture %s and reconstruction %s", cap.id, rec.id)
        return Saved(cap.id, rec.id, cap.path)

    def save_visit_landmarks(self, visit, landmarks: dict, reconstruction_id: str) -> dict:
        """Store landmarks placed on a saved surface with its visit (and who placed them)."""
        record = visit.record if isinstance(visit, VisitInfo) else visit
        return self.study.save_visit_landmarks(record, landmarks, reconstruction=reconstruction_id)
