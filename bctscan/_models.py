"""Validated, frozen settings models and their loading from JSON/YAML (one place for all)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from bctscan.errors import InputError

_M = TypeVar("_M", bound=BaseModel)


class FrozenModel(BaseModel):
    """Base of every settings model: immutable, unknown fields rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    def save(self, path: str | Path) -> None:
        """Write as JSON (``.json``) or YAML (``.yaml``/``.yml``), atomically (:func:`save_model`).

        Parameters
        ----------
        path : path
        """
        save_model(self, path)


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
        If the file is missing, not JSON/YAML, or fails validation; the message names the
        file and the first offending field.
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
