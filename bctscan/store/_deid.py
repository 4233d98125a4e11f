"""De-identification of exports: DICOM PS3.15 Annex E, applied to the store's records and files.

The Basic Application Level Confidentiality Profile with the *Retain Longitudinal Temporal
Information with Modified Dates* option.

What changes, per category (the export manifest's ``deidentification`` section counts them):

- **identity**: ``patient_identity`` rows are not exported (name, birth date, hospital
  number: "X" in Annex E).
- **notes**: free-text visit notes are dropped unless the exporter opts in.
- **dates**: every date and time (visit dates, ``created_at``, ``captured_at``, frame
  trigger times, ``created`` in capture, result and calibration files, audit times) moves
  by a whole number of days drawn once per patient, uniform in -365..-1 or 1..365, kept
  secret in the source study (table ``deid_secret``, never exported); intervals between a
  patient's visits are preserved. Items shared between patients (calibrations) move by a
  separate study-wide offset. The export's own date is not written.
- **devices**: camera serials, body serials and device ids (capture.json, rig.json,
  calibration and other JSON files) and rig names become stable pseudonyms
  (``dev-`` + HMAC-SHA-256 with a per-study secret key, 12 hex digits).
- **operators**: user names become pseudonyms (``op-...``, same key); roles are kept.
- **free metadata**: the capture's ``meta`` dict, each frame's camera-specific ``extra`` and
  unknown files (neither image, JSON, PLY nor NPY) are dropped.
- **image metadata**: JPEG files are rewritten segment by segment: every APPn segment
  (EXIF with its thumbnail and maker notes, XMP, ICC profile, IPTC/Photoshop, JFIF, MPF)
  and every COM segment is removed and bytes after the end-of-image marker are dropped,
  while quantisation and Huffman tables, frame and scan headers and the entropy-coded data
  are copied unchanged, so the decoded pixels are bit-identical (only a minimal Adobe
  APP14 colour-transform flag is kept, because it changes how colours decode). PNG keeps
  only IHDR, PLTE, IDAT, IEND, tRNS, gAMA, cHRM, sRGB and sBIT (text, time, EXIF and
  ICC chunks go). TIFF is re-encoded losslessly (deflate) without any tag besides the
  image structure. An EXIF orientation flag goes too: viewers show the pixels as stored.
  Other image formats (camera raw files) cannot be cleaned and make the export refuse
  (the cleaners: :mod:`bctscan.store._clean`).
- **meshes**: comment and obj_info lines leave PLY headers.

Files change, so their checksums, the content addresses of captures and calibrations and
the keys of results are computed afresh; record ids (random UUIDs) and pseudonymous study
IDs stay, so a later export of the same patients merges on import.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import hmac
import re
import secrets
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import select

from bctscan.errors import StoreError
from bctscan.store._clean import clean_image

PROFILE = "DICOM PS3.15 Annex E Basic Application Level Confidentiality Profile"
OPTIONS = ("Retain Longitudinal Temporal Information with Modified Dates Option",)
MAX_SHIFT_DAYS = 365
STUDY_SCOPE = "study"

#: JSON keys whose values are device identifiers (replaced by pseudonyms).
_DEVICE_KEY = re.compile(r"serial|device_?id|^device$|^camera_?id$|^body_?id$|^uuid$|^mac", re.I)
#: JSON keys of free text about people and places (dropped).
_FREE_TEXT_KEY = re.compile(
    r"^(notes?|comments?|description|operator|user(name)?|owner|artist|author|"
    r"patient.*|institution.*|station.*|physician.*|label|copyright|location|gps.*)$",
    re.I,
)
#: JSON keys of times (shifted).
_TIME_KEY = re.compile(
    r"^(created|modified|date|time|timestamp|datetime)$|_(at|date|time|timestamp)$", re.I
)
_ISO_DATE = re.compile(r"^\d{4}-\d{2}-\d{2}([T ][0-9:.]+([+-]\d{2}:?\d{2}|Z)?)?$")


def random_offset() -> int:
    """Draw a date shift from the OS's secure source.

    Returns
    -------
    int
        Whole days, uniform in -365..-1 or 1..365 (never 0).
    """
    k = secrets.randbelow(2 * MAX_SHIFT_DAYS)
    return k - MAX_SHIFT_DAYS if k < MAX_SHIFT_DAYS else k - MAX_SHIFT_DAYS + 1


def load_secrets(s, patient_ids) -> tuple[bytes, int, dict[str, int]]:
    """Read the study's de-identification secrets, creating those missing.

    Missing secrets are created once, in this write transaction (table ``deid_secret``).

    Parameters
    ----------
    s : sqlalchemy.orm.Session
        The session of a write transaction.
    patient_ids : sequence of str
        The ids of the patients to export.

    Returns
    -------
    key : bytes
        The study's pseudonym key (32 bytes, for HMAC-SHA-256).
    study_offset : int
        The shift of items shared between patients, whole days.
    offsets : dict of str -> int
        Each patient's shift, whole days, by patient id.
    """
    from bctscan.store._models import DeidSecretRow, utcnow

    rows = {
        r.scope: r
        for r in s.scalars(
            select(DeidSecretRow).where(DeidSecretRow.scope.in_([STUDY_SCOPE, *patient_ids]))
        )
    }
    if STUDY_SCOPE not in rows:
        rows[STUDY_SCOPE] = DeidSecretRow(
            scope=STUDY_SCOPE,
            day_offset=random_offset(),
            hmac_key=secrets.token_hex(32),
            created_at=utcnow(),
        )
        s.add(rows[STUDY_SCOPE])
    for pid in patient_ids:
        if pid not in rows:
            rows[pid] = DeidSecretRow(scope=pid, day_offset=random_offset(), created_at=utcnow())
            s.add(rows[pid])
    study = rows[STUDY_SCOPE]
    return (
        bytes.fromhex(study.hmac_key),
        study.day_offset,
        {p: rows[p].day_offset for p in patient_ids},
    )


# -- records and JSON --------------------------------------------------------------------
@dataclass
class Deidentifier:
    """Applies one export's shifts and pseudonyms, and counts what it changed."""

    key: bytes
    study_offset: int
    offsets: dict[str, int]
    removed: Counter = field(default_factory=Counter)
    changed: Counter = field(default_factory=Counter)
    image_metadata: dict[str, list[str]] = field(default_factory=dict)
    dropped_files: list[str] = field(default_factory=list)

    def pseudonym(self, kind: str, value: Any) -> Any:
        """Replace a value by its stable pseudonym.

        Parameters
        ----------
        kind : str
            The pseudonym's prefix (``"dev"``, ``"op"``, ``"name"``); part of the hash.
        value : object
            The value to replace; its ``str`` is hashed.

        Returns
        -------
        object
            ``kind-`` + the first 12 hex digits of HMAC-SHA-256 with the study's key; None
            and ``""`` are returned as they are.
        """
        if value is None or value == "":
            return value
        digest = hmac.new(self.key, f"{kind}:{value}".encode(), hashlib.sha256).hexdigest()
        return f"{kind}-{digest[:12]}"

    def days(self, scope: str | None) -> int:
        """Give the date shift of a scope.

        Parameters
        ----------
        scope : str or None
            A patient id, or None for items shared between patients.

        Returns
        -------
        int
            The patient's shift in whole days; the study-wide one for None or a patient
            without one.
        """
        return self.offsets.get(scope, self.study_offset) if scope else self.study_offset

    def shift(self, value: Any, days: int) -> Any:
        """Move a date, datetime, ISO string or epoch seconds by ``days``.

        Parameters
        ----------
        value : date, datetime, str, int or float
            The time; numbers are epoch seconds.
        days : int
            The shift, whole days.

        Returns
        -------
        object
            The shifted value, of the same kind (ISO strings come back in ISO form); None
            and booleans are returned as they are; None for a string that is not a time in
            a form that can be shifted (the caller drops it).
        """
        if value is None or isinstance(value, bool):
            return value
        if isinstance(value, (_dt.date, _dt.datetime)):
            self.changed["dates shifted"] += 1
            return value + _dt.timedelta(days=days)
        if isinstance(value, (int, float)):
            self.changed["dates shifted"] += 1
            return value + days * 86400
        if isinstance(value, str) and _ISO_DATE.match(value.strip()):
            text = value.strip().replace("Z", "+00:00")
            try:
                parsed = (
                    _dt.date.fromisoformat(text)
                    if len(text) == 10
                    else _dt.datetime.fromisoformat(text)
                )
            except ValueError:
                return None
            self.changed["dates shifted"] += 1
            return (parsed + _dt.timedelta(days=days)).isoformat()
        return None  # a time in a form we cannot shift: not written

    def scrub(self, obj: Any, days: int, *, where: str) -> Any:
        """Clean JSON data: device ids -> pseudonyms, free text dropped, times shifted.

        See the module docstring; what changes is counted in ``removed`` and ``changed``.

        Parameters
        ----------
        obj : object
            The JSON value (dicts and lists are cleaned recursively).
        days : int
            The date shift, whole days.
        where : str
            What the data is, for the counts (``"rig profile"``, say).

        Returns
        -------
        object
            A cleaned copy; ``obj`` is not changed.
        """
        if isinstance(obj, dict):
            out = {}
            for k, v in obj.items():
                ks = str(k)
                if _FREE_TEXT_KEY.match(ks):
                    self.removed[f"free text ({where})"] += 1
                    continue
                if _DEVICE_KEY.search(ks) and isinstance(v, (str, int)) and not isinstance(v, bool):
                    if v not in ("", None):
                        self.changed["device ids replaced"] += 1
                    out[k] = self.pseudonym("dev", v)
                elif ks.lower() == "name" and isinstance(v, str):
                    self.changed["names replaced"] += 1
                    out[k] = self.pseudonym("name", v)
                elif (
                    _TIME_KEY.search(ks)
                    and isinstance(v, (str, int, float))
                    and not isinstance(v, bool)
                ):
                    shifted = self.shift(v, days)
                    if shifted is None:
                        self.removed[f"unreadable times ({where})"] += 1
                        continue
                    out[k] = shifted
                else:
                    out[k] = self.scrub(v, days, where=where)
            return out
        if isinstance(obj, list):
            return [self.scrub(v, days, where=where) for v in obj]
        if isinstance(obj, str) and _ISO_DATE.match(obj.strip()):
            return self.shift(obj, days)
        return obj

    def row_dates(self, d: dict, cols: tuple[str, ...], days: int) -> None:
        """Shift ISO strings of a row dict in place (the manifest's row format).

        Parameters
        ----------
        d : dict
            The row; changed in place.
        cols : tuple of str
            The columns holding times (None values and absent columns are skipped).
        days : int
            The shift, whole days.
        """
        for c in cols:
            if d.get(c) is not None:
                d[c] = self.shift(d[c], days)

    def image(self, zip_path: str, name: str, data: bytes, what: str) -> bytes:
        """Clean an image of metadata (:func:`clean_image`) and record what was removed.

        Parameters
        ----------
        zip_path : str
            Where the image is in the export, the key of ``image_metadata``.
        name : str
            The file name (its suffix picks the format).
        data : bytes
            The file.
        what : str
            What the image belongs to, for messages (``"capture <id>"``, say).

        Returns
        -------
        bytes
            The cleaned file.

        Raises
        ------
        bctscan.errors.StoreError
            The image cannot be read or cleaned (a raw file, say): the export is refused.
        """
        try:
            new, removed = clean_image(name, data)
        except ValueError as exc:
            raise StoreError(
                f"cannot export {what} de-identified: {name} ({exc}) cannot be cleaned of "
                f"metadata; export it identified (admin, for the clinic's own backup) or leave "
                f"it out"
            ) from None
        except Exception as exc:  # noqa: BLE001 - a TIFF Pillow cannot read
            raise StoreError(
                f"cannot export {what} de-identified: {name} cannot be read ({exc}); "
                f"leave it out or export it identified"
            ) from None
        if removed:
            self.image_metadata[zip_path] = removed
            self.removed["image metadata segments"] += len(removed)
        return new

    def report(self, *, include_notes: bool) -> dict:
        """Summarise what was de-identified, for the manifest's ``deidentification`` section.

        Parameters
        ----------
        include_notes : bool
            Whether the export kept visit notes.

        Returns
        -------
        dict
            The profile and options, the date-shift rule, what became of notes, and the
            counts of what was removed and changed, per category and per image.
        """
        return {
            "profile": PROFILE,
            "options": list(OPTIONS),
            "date_shift": "whole days per patient, secret, in -365..-1 or 1..365; "
            "shared items by a study-wide offset",
            "notes": "included as written (free text: check it)" if include_notes else "removed",
            "removed": dict(sorted(self.removed.items())),
            "changed": dict(sorted(self.changed.items())),
            "image_metadata_removed": dict(sorted(self.image_metadata.items())),
            "files_dropped": sorted(self.dropped_files),
        }
