"""The one result key: where a reconstruction of given inputs, params and code is kept.

A result's key is the SHA-256 of (the capture's ``capture.json`` checksum, the calibration
file's checksum, the params as canonical JSON, the code version). The study store files
results under it and batch reprocessing names its output folders with it, so the same capture
reconstructed the same way has the same key everywhere, and new params or a new release give
a new key beside the old one (history is never overwritten).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from bctscan._json import canonical_json, jsonable


def result_key(
    capture_sha256: str,
    calibration_sha256: str | None,
    params: Any,
    code_version: str | None = None,
) -> str:
    """The key a result is stored under.

    Parameters
    ----------
    capture_sha256 : str
        SHA-256 (hex) of the capture folder's ``capture.json`` (which lists every file's
        checksum).
    calibration_sha256 : str or None
        SHA-256 (hex) of the calibration JSON file, None when there is none.
    params : ReconstructionParams, dict or None
        The reconstruction parameters (``None`` is the same as ``{}``).
    code_version : str, optional
        Default: this bctscan's version.

    Returns
    -------
    str
        64 hex digits.
    """
    if code_version is None:
        from bctscan import __version__ as code_version
    doc = {
        "inputs": {"capture": capture_sha256, "calibration": calibration_sha256},
        "params": jsonable(params if params is not None else {}),
        "code_version": code_version,
    }
    return hashlib.sha256(canonical_json(doc)).hexdigest()


def result_key_for_files(
    capture_folder: str | Path,
    calibration: str | Path | None,
    params: Any,
    code_version: str | None = None,
) -> str:
    """:func:`result_key` of a capture folder and a calibration file on disk.

    Parameters
    ----------
    capture_folder : path
        The folder holding ``capture.json``.
    calibration : path or None
        The calibration JSON file.
    params, code_version
        As :func:`result_key`.

    Returns
    -------
    str
        The key :meth:`bctscan.store.Study.result_key` gives once the capture and this
        calibration file are in a study.

    Raises
    ------
    InputError
        If ``capture.json`` or the calibration file cannot be read.
    """
    from bctscan.errors import InputError
    from bctscan.rig._capture_folder import CAPTURE_META, sha256_file

    meta = Path(capture_folder) / CAPTURE_META
    try:
        cap_sha = sha256_file(meta)
        cal_sha = sha256_file(calibration) if calibration is not None else None
    except OSError as exc:
        raise InputError(
            f"cannot read {exc.filename or meta} to key its result: {exc.strerror or exc}"
        ) from None
    return result_key(cap_sha, cal_sha, params, code_version)
