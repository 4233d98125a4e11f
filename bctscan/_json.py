"""The one JSON helper: library values (pydantic models, numpy, paths, dates) as plain JSON.

Used wherever a result, its params, QA flags or metrics are written or hashed: the study
store (records and result keys), the validation summary, the app's saved metrics; and
:func:`read_json` for the library's own JSON files (a calibration, a batch result).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path
from typing import Any

from bctscan.errors import InputError


def jsonable(obj: Any, *, strict: bool = True) -> Any:
    """``obj`` as plain JSON values (dict, list, str, int, float, bool, None).

    Parameters
    ----------
    obj : object
        Pydantic models (their JSON dump), dicts (keys made strings), lists and tuples, numpy
        scalars and arrays (``tolist()``), dates and datetimes (ISO 8601), paths (strings).
    strict : bool
        True (for what is stored and hashed): any other type raises. False (for summaries
        meant to be read): any other value is written as ``str(value)``.

    Returns
    -------
    object
        NaN and infinities become None ("not available": JSON, and PostgreSQL, have no NaN).

    Raises
    ------
    InputError
        ``strict`` and a value of another type; the message names the type.
    """
    if hasattr(obj, "model_dump"):
        return jsonable(obj.model_dump(mode="json"), strict=strict)
    if isinstance(obj, dict):
        return {str(k): jsonable(v, strict=strict) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, strict=strict) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return jsonable(obj.tolist(), strict=strict)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, (_dt.date, _dt.datetime)):
        return obj.isoformat()
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if not strict:
        return str(obj)
    raise InputError(
        f"cannot store value of type {type(obj).__name__} ({obj!r}); "
        f"use plain numbers, strings, lists and dicts"
    )


def canonical_json(obj: Any) -> bytes:
    """The canonical JSON bytes of ``obj`` (sorted keys, no spaces), for hashing.

    Parameters
    ----------
    obj : object
        Anything :func:`jsonable` accepts in strict mode.

    Returns
    -------
    bytes
        UTF-8; equal values give equal bytes.
    """
    return json.dumps(jsonable(obj), sort_keys=True, separators=(",", ":")).encode()


def read_json(path: str | Path, *, what: str, fix: str) -> Any:
    """Read a JSON file the library wrote, with a message naming it on any problem.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What it holds, for messages (``"calibration"``, ``"batch result"``).
    fix : str
        What to do when it is not JSON (``"create one with 'bctscan calibrate'"``).

    Returns
    -------
    object
        The parsed JSON value.

    Raises
    ------
    InputError
        ``"cannot read <what> <path>: <reason>"`` when the file cannot be read,
        ``"<what> <path> is not JSON; <fix>"`` when it holds something else.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError(f"{what} {path} is not JSON; {fix}") from None
