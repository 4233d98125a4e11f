"""Measures the app keeps on this workstation, per study and result, so that a visit's numbers
show at once the next time; never kept longer than the result they were measured on."""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any

log = logging.getLogger("bctscan_ui.measures_cache")
_MEMORY: dict[str, dict[str, Any]] = {}


def measures_key(recon, landmarks_record: dict | None) -> str:
    """The cache key of a result's measures: the surface, its landmarks, the library version.

    Parameters
    ----------
    recon : bctscan.store.StoredReconstruction
        The result.
    landmarks_record : dict or None
        The landmarks stored with its visit (None: proposed ones are measured).

    Returns
    -------
    str
        A hex digest.
    """
    import bctscan

    text = json.dumps(
        [recon.id, recon.mesh_sha256, landmarks_record, bctscan.__version__],
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _cache_dir(study_uuid: str) -> Path:
    """One folder per study, so that each study's entries can be checked against it."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bctscan" / "measures" / study_uuid


def _cache_file(study_uuid: str, recon_id: str, key: str) -> Path:
    # named by the result, so that an entry whose result is gone can be found and deleted
    return _cache_dir(study_uuid) / f"{recon_id}.{key}.json"


def cached_measures(study_uuid: str, recon_id: str, key: str) -> dict[str, Any] | None:
    """The measures kept under ``key`` (memory, then the cache folder), or None.

    Parameters
    ----------
    study_uuid : str
        The study's ``uuid``.
    recon_id : str
        The result measured.
    key : str
        From :func:`measures_key`.

    Returns
    -------
    dict or None
        ``{"measures": Measures.as_dict(), "landmarks": Landmarks.as_dict()}``.
    """
    if key in _MEMORY:
        return _MEMORY[key]
    try:
        found = json.loads(_cache_file(study_uuid, recon_id, key).read_text())
    except (OSError, ValueError):
        return None
    _MEMORY[key] = found
    return found


def keep_measures(study_uuid: str, recon_id: str, key: str, found: dict[str, Any]) -> None:
    """Keep measures under ``key`` (a cache folder that cannot be written is only logged).

    Parameters
    ----------
    study_uuid : str
        The study's ``uuid``.
    recon_id : str
        The result measured.
    key : str
        From :func:`measures_key`.
    found : dict
        What :func:`measure_surface` returned.
    """
    from bctscan.io import atomic_write_bytes

    _MEMORY[key] = found
    try:
        p = _cache_file(study_uuid, recon_id, key)
        p.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(p, json.dumps(found).encode())
    except OSError as exc:
        log.warning("measures not cached: %s", exc)


def forget_gone_measures(study) -> int:
    """Delete the kept measures of results no longer in the study (a purged patient's).

    A purge may run on another workstation or from the command line; each app checks its own
    cache against the study when an operator logs in. Results in the trash are kept (they can
    be restored); entries of the earlier layout (no study folder) are deleted, as they cannot
    be checked.

    Parameters
    ----------
    study : bctscan.store.Study
        Logged in.

    Returns
    -------
    int
        Files deleted.
    """
    from bctscan.errors import StoreError

    d = _cache_dir(study.uuid)
    # entries of an earlier layout (no study folder, no result id) cannot be checked: dropped
    doomed = sorted(d.parent.glob("*.json")) if d.parent.is_dir() else []
    known: dict[str, bool] = {}
    for p in sorted(d.glob("*.json")) if d.is_dir() else []:
        recon_id = p.name.split(".", 1)[0]
        if recon_id not in known:
            try:
                study.reconstruction(recon_id)
                known[recon_id] = True
            except StoreError:
                known[recon_id] = False
        if not known[recon_id]:
            doomed.append(p)
    gone = 0
    for p in doomed:
        try:
            p.unlink()
            gone += 1
        except OSError as exc:
            log.warning("kept measures %s not deleted: %s", p.name, exc)
    _MEMORY.clear()
    return gone
