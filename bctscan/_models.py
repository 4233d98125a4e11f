"""Validated, frozen settings models and their loading from JSON/YAML (one place for all).

Every file format has its own schema version, kept beside its reader and writer
(``PARAMS_SCHEMA_VERSION`` with the parameters, ``CALIBRATION_SCHEMA_VERSION`` with the
calibration file, ...). A reader reads its format's older versions and refuses a newer one
through :func:`check_schema_version`; a model with a ``schema_version`` field does so by itself
(the field's default is the version this bctscan writes).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from bctscan.errors import InputError

_M = TypeVar("_M", bound=BaseModel)


class FrozenModel(BaseModel):
    """Base of every settings model: immutable, unknown fields rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _schema_not_newer(cls, data: Any) -> Any:
        # also for a model validated from a dict, or nested in another (a scene's rig profile)
        current = _schema_of(cls)
        if current is not None and isinstance(data, Mapping):
            check_schema_version(data, current, what=cls.__name__)
        return data

    def save(self, path: str | Path) -> None:
        """Write as JSON (``.json``) or YAML (``.yaml``/``.yml``), atomically (:func:`save_model`).

        Parameters
        ----------
        path : path
        """
        save_model(self, path)


def _schema_of(cls: type[BaseModel]) -> int | None:
    """The schema version ``cls`` writes (its ``schema_version`` field's default), or None."""
    field = cls.model_fields.get("schema_version")
    default = None if field is None else field.default
    return default if isinstance(default, int) and not isinstance(default, bool) else None


def check_schema_version(doc: Mapping[str, Any], current: int, *, what: str) -> int:
    """The schema version of a document read from a file; refuses one newer than ``current``.

    Parameters
    ----------
    doc : mapping
        The parsed file; its ``schema_version`` (missing: 1, files from before versioning).
    current : int
        The newest version of this format that this bctscan reads (the one it writes).
    what : str
        The file, for the message (e.g. ``"calibration /data/calib.json"``).

    Returns
    -------
    int
        The document's version, ``current`` or older (a reader converts older ones).

    Raises
    ------
    InputError
        The version is not a whole number, or it is newer than ``current``: the file was
        written by a newer bctscan; the message names the file, both versions and what to do.
    """
    found = doc.get("schema_version", 1)
    if isinstance(found, bool) or not isinstance(found, int):
        raise InputError(f"{what}: schema_version {found!r} is not a whole number; it is damaged")
    if found > current:
        raise InputError(
            f"{what} has schema version {found}, but this bctscan reads up to version "
            f"{current}: it was written by a newer bctscan; update bctscan to read it"
        )
    return found


def load_model(cls: type[_M], path: str | Path, *, what: str) -> _M:
    """Load and validate a pydantic model from a JSON or YAML file.

    Parameters
    ----------
    cls : type of pydantic.BaseModel
        The model to validate against.
    path : str or Path
        The file; ``.yaml``/``.yml`` is read as YAML, anything else as JSON.
    what : str
        What the file holds, for messages (e.g. ``"rig profile"``).

    Returns
    -------
    pydantic.BaseModel
        An instance of ``cls``.

    Raises
    ------
    InputError
        If the file is missing, not JSON/YAML, of a newer schema version than ``cls`` writes
        (:func:`check_schema_version`), or fails validation; the message names the file and
        the first offending field.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    try:
        data = (
            yaml.safe_load(text) if path.suffix.lower() in {".yaml", ".yml"} else json.loads(text)
        )
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise InputError(
            f"{what} {path} is not valid {path.suffix.lstrip('.') or 'JSON'}: {exc}"
        ) from None
    if not isinstance(data, dict):
        raise InputError(
            f"{what} {path} must hold a mapping of settings, not {type(data).__name__}"
        )
    current = _schema_of(cls)
    if current is not None:  # before validation: a newer schema's fields would be "unknown"
        check_schema_version(data, current, what=f"{what} {path}")
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        raise InputError(f"{what} {path}: {loc}: {err['msg']}") from None


def save_model(model: BaseModel, path: str | Path) -> None:
    """Write a model as JSON (``.json``, indented) or YAML (``.yaml``/``.yml``, fields in order).

    Parameters
    ----------
    model : pydantic model
    path : path
        Replaced atomically: a reader sees the old file or the new one, never half of it.
    """
    from bctscan.io import atomic_write_bytes

    path = Path(path)
    data = model.model_dump(mode="json")
    if path.suffix.lower() in {".yaml", ".yml"}:
        text = yaml.safe_dump(data, sort_keys=False)
    else:
        text = json.dumps(data, indent=2)
    atomic_write_bytes(path, text.encode())
