"""Names shared by the parts of :class:`bctscan.store.Study`: file names, roles, ids."""

from __future__ import annotations

import os
import re
import sys
import uuid
from pathlib import Path
from typing import Any

DB_FILE = "study.sqlite"

ARCHIVE_DIR = "archive"

KNOWN_REVISIONS = ("0001", "0002", "0003", "0004", "0005")

#: The one rule for a patient's pseudonymous study ID, wherever one is typed or checked (the
#: store, the command line, the app): 1-64 letters, digits, dots, underscores or dashes,
#: starting with a letter or digit. 64 is the database column's width and DICOM's limit for
#: the Patient ID the exports write.
STUDY_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")

#: What a study ID must be, in the words every refusal uses.
STUDY_ID_RULE = (
    "1-64 letters, digits or . _ -, starting with a letter or digit "
    "(a pseudonym, never the patient's name)"
)


def check_study_id(study_id: str) -> str:
    """Refuse a study ID that breaks the rule (:data:`STUDY_ID_RE`), in one message.

    Parameters
    ----------
    study_id : str
        The study ID as typed.

    Returns
    -------
    str
        ``study_id``, unchanged.

    Raises
    ------
    bctscan.errors.InputError
        ``"study ID '...' must be 1-64 letters, digits or . _ -, ..."``.
    """
    from bctscan.errors import InputError

    if not isinstance(study_id, str) or not STUDY_ID_RE.match(study_id):
        raise InputError(f"study ID {study_id!r} must be {STUDY_ID_RULE}")
    return study_id


#: Roles allowed to do each thing (enforced here, in the API, not only in the GUI).

CAN = {
    "identity": ("nurse", "admin"),
    "create": ("nurse", "researcher", "admin"),
    "trash": ("nurse", "admin"),
    "trash-result": ("nurse", "researcher", "admin"),
    "export": ("nurse", "researcher", "admin"),
    "export-identified": ("admin",),
    "import": ("admin",),
    "operators": ("admin",),
    "audit": ("researcher", "admin"),
}


def _new_id() -> str:
    return uuid.uuid4().hex


def _id_of(item: Any) -> str:
    return item if isinstance(item, str) else item.id


def default_location() -> str:
    r"""Where the study lives when none is named.

    Returns
    -------
    str
        ``$BCTSCAN_STORE``, else the platform's user data folder (``$XDG_DATA_HOME/bctscan``,
        ``~/.local/share/bctscan``; macOS ``~/Library/Application Support/bctscan``; Windows
        ``%LOCALAPPDATA%\bctscan``).
    """
    env = os.environ.get("BCTSCAN_STORE")
    if env:
        return env
    if sys.platform == "win32":  # pragma: no cover
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":  # pragma: no cover
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return str(base / "bctscan")


__all__ = [
    "ARCHIVE_DIR",
    "CAN",
    "DB_FILE",
    "KNOWN_REVISIONS",
    "STUDY_ID_RE",
    "STUDY_ID_RULE",
    "check_study_id",
    "_id_of",
    "_new_id",
    "default_location",
]
