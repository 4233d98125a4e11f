r"""Identifying fields sealed at rest with a key that is not in the study folder.

A patient's name, birth date and hospital number are stored only as one AES-256-GCM sealed
value per patient (``patient_identity.sealed``), bound to that patient's id (a sealed value
copied onto another patient does not open). The 32-byte key lives where the admin keeps it:

1. the file named by ``$BCTSCAN_IDENTITY_KEY``, else
2. ``~/.config/bctscan/identity.key`` (``$XDG_CONFIG_HOME``; ``%APPDATA%\bctscan`` on
   Windows), else
3. the operating system's keyring, when the optional ``keyring`` package is installed and
   holds a ``bctscan``/``identity-key`` entry.

The key file is created (mode 0600, folder 0700) when a study is created, when a study of an
older schema is upgraded, or at the first identity saved in a study that never had one. The
study records only the key's fingerprint (``study_meta.identity_key_id``), so a copied study
folder without the key shows no names, and a wrong key is recognised as such.

Only :class:`bctscan.store.Study`'s role-checked identity methods call :func:`unseal`.
"""

from __future__ import annotations

import base64
import datetime as _dt
import hashlib
import json
import os
import sys
from pathlib import Path

from bctscan.errors import StoreError

KEY_ENV = "BCTSCAN_IDENTITY_KEY"
KEY_BYTES = 32
META_KEY = "identity_key_id"
_VERSION = "v1."
_KEYRING = ("bctscan", "identity-key")


def default_key_path() -> Path:
    """Where the identity key lives by default.

    Returns
    -------
    Path
        ``$XDG_CONFIG_HOME/bctscan/identity.key`` (``~/.config``; ``%APPDATA%`` on Windows).
    """
    if sys.platform == "win32":  # pragma: no cover
        base = Path(os.environ.get("APPDATA") or Path.home() / "AppData" / "Roaming")
    else:
        base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return base / "bctscan" / "identity.key"


def key_path() -> Path:
    """Where the identity key file is looked for (and created).

    Returns
    -------
    Path
        ``$BCTSCAN_IDENTITY_KEY`` or :func:`default_key_path`.
    """
    env = os.environ.get(KEY_ENV)
    return Path(env).expanduser() if env else default_key_path()


def _decode(text: str, where: str) -> bytes:
    try:
        key = base64.urlsafe_b64decode(text.strip().encode())
    except (ValueError, TypeError):
        key = b""
    if len(key) != KEY_BYTES:
        raise StoreError(
            f"identity locked: {where} does not hold a bctscan identity key "
            f"({KEY_BYTES} bytes, base64); restore the right key file"
        )
    return key


def load_key() -> bytes | None:
    """The identity key, or None when it is not available here (see module docstring).

    Returns
    -------
    bytes or None
        The 32-byte key.

    Raises
    ------
    StoreError
        The key file exists but is unreadable or not a key.
    """
    path = key_path()
    try:
        return _decode(path.read_text(), str(path))
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise StoreError(
            f"identity locked: cannot read the key file {path} ({exc.strerror}); "
            f"check its permissions"
        ) from None
    if os.environ.get(KEY_ENV):
        return None  # the admin named a file: the keyring is not a silent substitute
    try:
        import keyring  # optional
    except ImportError:
        return None
    try:
        text = keyring.get_password(*_KEYRING)
    except Exception:  # noqa: BLE001 - no keyring backend on this machine
        return None
    return _decode(text, "the keyring entry bctscan/identity-key") if text else None


def create_key() -> bytes:
    """Create a new key file at :func:`key_path` (mode 0600, never overwriting one).

    Returns
    -------
    bytes
        The new 32-byte key.

    Raises
    ------
    StoreError
        The file cannot be written.
    """
    path = key_path()
    key = os.urandom(KEY_BYTES)
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        existing = load_key()
        if existing is None:  # pragma: no cover - removed in between
            raise StoreError(
                f"identity key file {path} vanished while being created; try again"
            ) from None
        return existing
    except OSError as exc:
        raise StoreError(
            f"cannot create the identity key file {path} ({exc.strerror}); set "
            f"${KEY_ENV} to a file in a folder you can write"
        ) from None
    with os.fdopen(fd, "w") as fh:
        fh.write(base64.urlsafe_b64encode(key).decode() + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    return key


def key_id(key: bytes) -> str:
    """The key's fingerprint (recorded in the study; reveals nothing about the key).

    Parameters
    ----------
    key : bytes
        The 32-byte key.

    Returns
    -------
    str
        32 hex digits.
    """
    return hashlib.sha256(b"bctscan identity key id\0" + key).hexdigest()[:32]


def _aad(patient_id: str) -> bytes:
    return b"bctscan patient identity\0" + patient_id.encode()


def seal(
    key: bytes,
    patient_id: str,
    name: str | None,
    birth_date: _dt.date | None,
    hospital_number: str | None,
) -> str:
    """The sealed (encrypted and authenticated) form of one patient's identifying fields.

    Parameters
    ----------
    key : bytes
        The 32-byte key.
    patient_id : str
        The patient's id; the sealed value opens only for it.
    name, hospital_number : str or None
        The fields as given.
    birth_date : date or None
        The birth date.

    Returns
    -------
    str
        A versioned, URL-safe base64 text (nonce + AES-256-GCM ciphertext).

    Raises
    ------
    InputError
        If ``birth_date`` is not a date.
    """
    from cryptography.hazmat.primitives.ciphers.aead import AESGCM

    if birth_date is not None and not isinstance(birth_date, _dt.date):
        from bctscan.errors import InputError

        raise InputError(f"birth date {birth_date!r} must be a date")
    doc = {
        "name": name,
        "birth_date": birth_date.isoformat() if birth_date else None,
        "hospital_number": hospital_number,
    }
    nonce = os.urandom(12)
    ct = AESGCM(key).encrypt(nonce, json.dumps(doc, sort_keys=True).encode(), _aad(patient_id))
    return _VERSION + base64.urlsafe_b64encode(nonce + ct).decode()


def unseal(
    key: bytes, patient_id: str, sealed: str
) -> tuple[str | None, _dt.date | None, str | None]:
    """The identifying fields from :func:`seal`'s output.

    Parameters
    ----------
    key : bytes
        The 32-byte key.
    patient_id : str
        The patient's id the value was sealed for.
    sealed : str
        :func:`seal`'s output.

    Returns
    -------
    tuple of (str or None, date or None, str or None)
        ``(name, birth_date, hospital_number)``.

    Raises
    ------
    StoreError
        Sealed with another key, damaged, or moved onto another patient.
    """
    from cryptography.exceptions import InvalidTag
    from cryptography.hazmat.primitives.ciphers.aead import AESGCM

    try:
        if not sealed.startswith(_VERSION):
            raise ValueError(sealed[:8])
        raw = base64.urlsafe_b64decode(sealed[len(_VERSION) :].encode())
        doc = json.loads(AESGCM(key).decrypt(raw[:12], raw[12:], _aad(patient_id)))
    except (InvalidTag, ValueError, TypeError):
        raise StoreError(
            f"identity locked: the identifying fields of patient {patient_id} do not "
            f"open with the key {key_path()} (another key, or altered); restore "
            f"the study's key file"
        ) from None
    bd = doc.get("birth_date")
    return doc.get("name"), _dt.date.fromisoformat(bd) if bd else None, doc.get("hospital_number")


def locked_error(what: str = "") -> StoreError:
    """The error for identity work without the key (one line, what to do).

    Parameters
    ----------
    what : str, optional
        Appended after "is not available" (e.g. ``" (the key file found is not this study's
        key)"``).

    Returns
    -------
    StoreError
        Not raised: the caller raises it.
    """
    path = key_path()
    return StoreError(
        f"identity locked: the key file {path} is not available{what}; ask the "
        f"admin who keeps it, and set ${KEY_ENV} to its path"
    )
