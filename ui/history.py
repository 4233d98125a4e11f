"""A patient's visit history and the stored result of one visit, read through the study.

Qt-free: the reads run in workers (:class:`ui.workers.Job`), the measures in a helper process
of their own (:func:`ui.procworker.measuring`), so neither the window nor the capture flow's
processing waits for them. Everything is a thin call over :class:`bctscan.store.Study`
(logged in as the operator: every read is audited as theirs) and :mod:`bctscan.assess`.

A visit's result is the newest result of its newest capture that has one (the surface
:meth:`bctscan.store.Study.previous_surface` compares a later visit with). Its landmarks are
those saved with the visit for that surface, else the library's proposal; its measures are
:func:`bctscan.assess.measure_torso` of the two. Measures take tens of seconds, so they are
kept per (result, landmarks, library version) in memory and in the user's cache folder: the
visit list and the result screen show the same numbers and compute them once.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bctscan.errors import BctscanError

from .measures_cache import cached_measures, keep_measures, measures_key

log = logging.getLogger("bctscan_ui.history")


class NewerResultError(BctscanError):
    """The stored result was made by a newer bctscan than this app."""


@dataclass(frozen=True)
class StoredResult:
    """One visit's stored result, as the result screen shows it.

    Attributes
    ----------
    study_id : str
        The patient's study ID.
    visit : bctscan.store.Visit
        The visit.
    visit_label : str
        "Follow-up 2026-03-31" (the visit list's words).
    capture : bctscan.store.Capture
        The capture the result was made from (its ``operator`` took it).
    recon : bctscan.store.StoredReconstruction
        The result.
    vertices : (V, 3) float ndarray, mm
        The stored surface, camera frame.
    faces : (F, 3) int ndarray
        Its triangles.
    landmarks : bctscan.assess.Landmarks or None
        Those saved with the visit for this surface (None: proposed when measured).
    landmarks_record : dict or None
        The stored record: ``placed_by``, ``placed_at``, ``reconstruction_id``.
    capture_dir : pathlib.Path
        The capture's archive folder (checked against its checksums).
    side_path : pathlib.Path or None
        Its side photograph, for the contour error.
    previous : (vertices, faces, label) or None
        The surface of the visit before this one, for the change map.
    """

    study_id: str
    visit: Any
    visit_label: str
    capture: Any
    recon: Any
    vertices: Any
    faces: Any
    landmarks: Any
    landmarks_record: dict | None
    capture_dir: Path
    side_path: Path | None
    previous: tuple | None


def check_version(recon) -> None:
    """Refuse a result made by a newer bctscan than this one (its files may say more than
    this app understands).

    Parameters
    ----------
    recon : bctscan.store.StoredReconstruction
        The stored result.

    Raises
    ------
    NewerResultError
        Its ``code_version`` is a later release than this app's.
    """
    import bctscan

    made, ours = _release(str(recon.code_version)), _release(bctscan.__version__)
    if made is None or ours is None or not any(ours):
        return  # a development build (0.0.0+source) or no version: nothing to compare
    width = max(len(made), len(ours))
    if made + (0,) * (width - len(made)) > ours + (0,) * (width - len(ours)):
        raise NewerResultError(
            f"This result was made by bctscan {recon.code_version}, a newer version than this "
            f"app ({bctscan.__version__}). Open it on a computer with bctscan "
            f"{recon.code_version} or later, or update this one."
        )


def _release(version: str) -> tuple[int, ...] | None:
    """(0, 3, 1) of "0.3.1", "0.3.1rc1" or "0.3.1+local"; None when it starts otherwise."""
    m = re.match(r"(\d+(?:\.\d+)*)", version.strip())
    return tuple(int(x) for x in m.group(1).split(".")) if m else None


def stored_landmarks(study, visit, recon) -> tuple[Any, dict | None]:
    """The landmarks saved with ``visit`` for the surface ``recon``.

    Parameters
    ----------
    study : bctscan.store.Study
        Logged in.
    visit : bctscan.store.Visit or str
        The visit.
    recon : bctscan.store.StoredReconstruction
        The surface they must belong to.

    Returns
    -------
    (Landmarks or None, dict or None)
        The landmarks and their stored record; (None, None) when none were saved for it.
    """
    from bctscan.assess import Landmarks

    rec = study.visit_landmarks(visit)
    if rec is None or rec.get("reconstruction_id") not in (None, recon.id):
        return None, None
    return Landmarks.from_dict(rec["landmarks"]), rec


def load_stored_result(study, study_id: str, visit, label: str) -> StoredResult:
    """Read a visit's stored result: surface, landmarks, capture folder, the earlier surface.

    Parameters
    ----------
    study : bctscan.store.Study
        Logged in (every read is audited as the operator's).
    study_id : str
        The patient's study ID.
    visit : bctscan.store.Visit
        The visit.
    label : str
        The visit's words ("Follow-up 2026-03-31").

    Returns
    -------
    StoredResult
        What the result screen shows.

    Raises
    ------
    bctscan.errors.StoreError
        The visit has no result, or a stored file is missing or damaged.
    NewerResultError
        The result was made by a newer bctscan.
    """
    from bctscan.clinic import stored_mesh
    from bctscan.errors import StoreError

    from .study import newest_result

    found = newest_result(study, visit)
    if found is None:
        raise StoreError(f"the visit {label} has no stored result to open")
    capture, recon = found
    check_version(recon)
    vertices, faces = stored_mesh(study, recon)
    folder = study.capture_folder(capture)  # every file checked against its checksum
    landmarks, record = stored_landmarks(study, visit, recon)
    previous = None
    earlier = study.previous_surface(visit.patient_id, visit)
    if earlier is not None:
        from .study import KIND_LABELS

        pv, precon = earlier
        check_version(precon)
        p_vertices, p_faces = stored_mesh(study, precon)
        previous = (p_vertices, p_faces, f"{KIND_LABELS.get(pv.kind, pv.kind)} {pv.date}")
    return StoredResult(
        study_id,
        visit,
        label,
        capture,
        recon,
        vertices,
        faces,
        landmarks,
        record,
        Path(folder.path),
        folder.side_path,
        previous,
    )


# -- measures ---------------------------------------------------------------------------------
def measure_surface(vertices, faces, landmarks=None, *, progress=None, cancel=None) -> dict:
    """:func:`bctscan.assess.measure_torso` of a surface (runs in the measures helper process).

    Parameters
    ----------
    vertices : (V, 3) float ndarray, mm
        The surface.
    faces : (F, 3) int ndarray
        Its triangles.
    landmarks : dict, optional
        ``Landmarks.as_dict()`` stored with the visit (default: the library's proposal).
    progress, cancel : optional
        As every helper target (unused: the measures are one step).

    Returns
    -------
    dict
        ``{"measures": Measures.as_dict(), "landmarks": Landmarks.as_dict()}``.
    """
    from bctscan.assess import Landmarks, detect_landmarks, measure_torso

    lm = Landmarks.from_dict(landmarks) if landmarks is not None else None
    if lm is None:
        lm = detect_landmarks(vertices, faces)
    m = measure_torso(vertices, faces, lm)
    return {"measures": m.as_dict(), "landmarks": lm.as_dict()}


def measures_of(study, visit, recon, *, cancel=None) -> dict[str, Any]:
    """The measures of a visit's result: kept ones, else measured now (and kept).

    Parameters
    ----------
    study : bctscan.store.Study
        Logged in.
    visit : bctscan.store.Visit
        The visit.
    recon : bctscan.store.StoredReconstruction
        Its result (:func:`ui.study.newest_result`).
    cancel : threading.Event, optional
        Passed to the helper process.

    Returns
    -------
    dict
        As :func:`measure_surface`.
    """
    from bctscan.clinic import stored_mesh

    from .procworker import measuring

    landmarks, record = stored_landmarks(study, visit, recon)
    key = measures_key(recon, record)
    found = cached_measures(study.uuid, recon.id, key)
    if found is not None:
        return found
    check_version(recon)
    v, f = stored_mesh(study, recon)
    doc = landmarks.as_dict() if landmarks is not None else None
    found = measuring().call("bctscan_ui.history:measure_surface", v, f, doc, cancel=cancel)
    keep_measures(study.uuid, recon.id, key, found)
    return found
