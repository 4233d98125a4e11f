"""The capture folder: one stereo shot on disk, written once, atomically, never modified.

Layout::

    CAPTURE/
      capture.json     metadata: files with SHA-256, trigger times, skew, serials
      rig.json         the RigProfile in force
      left.<ext>       the left camera's file exactly as delivered
      right.<ext>
      side.<ext>       optional side view
      ...              optional extras (the virtual rig adds calib/ and truth/)

The folder is assembled under a hidden temporary name beside its destination, every file
fsynced, then renamed into place in one step: a crash leaves either nothing or a complete
capture, never half of one. Files are made read-only.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import shutil
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bctscan._models import check_schema_version
from bctscan.constants import CAPTURE_SCHEMA_VERSION
from bctscan.errors import InputError
from bctscan.rig._devices import Frame
from bctscan.rig._profile import RigProfile
from bctscan.rig._rig import StereoShot

CAPTURE_META = "capture.json"
RIG_PROFILE = "rig.json"


def sha256_bytes(data: bytes) -> str:
    """SHA-256 of ``data``.

    Parameters
    ----------
    data : bytes
        The content.

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path) -> str:
    """SHA-256 of a file's content, read in 1 MiB chunks.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    str
        64 hex digits.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _write_synced(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


#: Windows cannot open a directory with ``os.open`` (tests patch this to check both paths).
_WINDOWS = os.name == "nt"


def _fsync_dir(path: Path) -> None:
    """Make a rename or a new entry in ``path`` durable (POSIX: fsync the directory).

    A no-op on Windows: a directory cannot be opened there, and NTFS journals its metadata
    (names, renames) itself, so a completed rename survives a crash without it.
    """
    if _WINDOWS:
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _frame_meta(frame: Frame, file: str) -> dict:
    return {
        "file": file,
        "sha256": sha256_bytes(frame.data),
        "bytes": len(frame.data),
        "timestamp": frame.timestamp,
        "serial": frame.serial,
        "exposure_s": frame.exposure_s,
        "iso": frame.iso,
        "extra": frame.extra,
    }


def write_capture(
    dest: str | Path,
    shot: StereoShot,
    profile: RigProfile,
    *,
    extra_files: dict[str, bytes] | None = None,
    meta: dict | None = None,
) -> CaptureFolder:
    """Write a stereo shot as a new capture folder, atomically.

    Parameters
    ----------
    dest : path
        The folder to create. It must not exist: captures are never overwritten.
    shot : StereoShot
    profile : RigProfile
    extra_files : dict of relative path -> bytes, optional
        More files to include (checksummed like the images).
    meta : dict, optional
        Extra JSON-serialisable metadata stored under ``"meta"`` (patient-free: no names).

    Returns
    -------
    CaptureFolder
    """
    dest = Path(dest)
    if dest.exists():
        raise InputError(f"capture folder {dest} already exists; captures are never overwritten")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".partial", dir=dest.parent))
    try:
        files: dict[str, dict] = {}
        frames = {"left": shot.left, "right": shot.right}
        if shot.side is not None:
            frames["side"] = shot.side
        for role, frame in frames.items():
            name = f"{role}{frame.suffix}"
            _write_synced(tmp / name, frame.data)
            files[role] = _frame_meta(frame, name)
        extras = {}
        reserved = {CAPTURE_META, RIG_PROFILE, *(m["file"] for m in files.values())}
        for rel, data in (extra_files or {}).items():
            rel_path = Path(rel)
            if rel_path.is_absolute() or ".." in rel_path.parts or not rel_path.parts:
                raise InputError(
                    f"extra capture file {rel!r} must be a relative path inside the capture"
                )
            if rel_path.as_posix() in reserved:
                raise InputError(
                    f"extra capture file {rel!r} would replace the capture's own {rel_path.name}"
                )
            _write_synced(tmp / rel_path, data)
            extras[rel_path.as_posix()] = sha256_bytes(data)
        rig_text = profile.to_json().encode()
        _write_synced(tmp / RIG_PROFILE, rig_text)
        doc = {
            "schema_version": CAPTURE_SCHEMA_VERSION,
            "created": _dt.datetime.now(_dt.UTC).isoformat(),
            "frames": files,
            "skew_s": shot.skew_s,
            "rig_profile": {"file": RIG_PROFILE, "sha256": sha256_bytes(rig_text)},
            "extra_files": extras,
            "meta": meta or {},
        }
        _write_synced(tmp / CAPTURE_META, json.dumps(doc, indent=2).encode())
        for p in tmp.rglob("*"):
            if p.is_dir():
                _fsync_dir(p)
        _fsync_dir(tmp)
        for p in tmp.rglob("*"):
            if p.is_file():
                p.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
        try:
            os.rename(tmp, dest)
        except OSError:
            if dest.exists():  # created by someone else meanwhile
                raise InputError(
                    f"capture folder {dest} already exists; captures are never overwritten"
                ) from None
            raise
        _fsync_dir(dest.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return CaptureFolder(dest)


@dataclass
class CaptureFolder:
    """A capture folder on disk (see module docstring for the layout)."""

    path: Path

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        meta_path = self.path / CAPTURE_META
        if not meta_path.is_file():
            raise InputError(f"{self.path} is not a capture folder: {CAPTURE_META} is missing")
        try:
            self.meta = json.loads(meta_path.read_text())
            self.frames: dict = self.meta["frames"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise InputError(f"{meta_path} is damaged: {exc}") from None
        # a capture written by a newer bctscan may record what this one cannot read
        check_schema_version(self.meta, CAPTURE_SCHEMA_VERSION, what=f"capture {meta_path}")

    def image_path(self, role: str) -> Path | None:
        """Path of one image of the capture.

        Parameters
        ----------
        role : str
            ``"left"``, ``"right"`` or ``"side"``.

        Returns
        -------
        Path or None
            None if the capture has no such image.
        """
        entry = self.frames.get(role)
        return self.path / entry["file"] if entry else None

    @property
    def left_path(self) -> Path:
        """The left image's path.

        Returns
        -------
        Path
            (None only for a damaged ``capture.json`` that lists no left image.)
        """
        # typed Path because every capture written has both images and the readers rely on it
        return self.image_path("left")  # type: ignore[return-value]

    @property
    def right_path(self) -> Path:
        """The right image's path.

        Returns
        -------
        Path
            (None only for a damaged ``capture.json`` that lists no right image.)
        """
        # typed Path because every capture written has both images and the readers rely on it
        return self.image_path("right")  # type: ignore[return-value]

    @property
    def side_path(self) -> Path | None:
        """The side view's path, or None without one.

        Returns
        -------
        Path or None
        """
        return self.image_path("side")

    @property
    def skew_s(self) -> float:
        """The stereo pair's recorded skew, s (0 when none was recorded).

        Returns
        -------
        float
        """
        return float(self.meta.get("skew_s", 0.0))

    def profile(self) -> RigProfile:
        """The rig profile the capture was taken with (its ``rig.json``).

        Returns
        -------
        RigProfile

        Raises
        ------
        InputError
            If ``rig.json`` is missing or invalid.
        """
        return RigProfile.load(self.path / RIG_PROFILE)

    def verify(self) -> list[str]:
        """Check every listed file against its checksum.

        Returns
        -------
        list of str
            One plain-words problem per missing or altered file; empty when intact.
        """
        problems = []
        expected = {e["file"]: e["sha256"] for e in self.frames.values()}
        expected[RIG_PROFILE] = self.meta["rig_profile"]["sha256"]
        expected.update(self.meta.get("extra_files", {}))
        for rel, digest in expected.items():
            p = self.path / rel
            if not p.is_file():
                problems.append(f"{p}: missing")
            elif sha256_file(p) != digest:
                problems.append(f"{p}: altered (checksum mismatch)")
        return problems

    def read(self, role: str, *, grey: bool = True) -> np.ndarray:
        """Decode one image of the capture (see :func:`bctscan.io.read_image`).

        Parameters
        ----------
        role : str
            ``"left"``, ``"right"`` or ``"side"``.
        grey : bool, default True
            Decode as one channel.

        Returns
        -------
        (H, W) or (H, W, 3) uint8 or uint16 ndarray
            Grey, or BGR colour, at the file's own bit depth.

        Raises
        ------
        InputError
            If the capture has no such image or it cannot be decoded.
        """
        from bctscan.io import read_image

        path = self.image_path(role)
        if path is None:
            raise InputError(f"capture {self.path} has no {role} image")
        return read_image(path, grey=grey)


#: Suffix of the folder that keeps the pictures of a capture that failed half way.
INCOMPLETE_SUFFIX = ".incomplete"
INCOMPLETE_NOTE = "incomplete.json"


def keep_incomplete(dest: str | Path, frames: dict[str, Frame], problems: list[str]) -> Path:
    """Keep the pictures that did arrive from a capture that failed, beside where it was going.

    The folder is ``DEST.incomplete`` (``DEST.incomplete-2`` and so on if that exists), written
    atomically like a capture; it has no ``capture.json``, so nothing takes it for a capture,
    and its :data:`INCOMPLETE_NOTE` says what happened. Files are exactly as delivered and
    read-only.

    Parameters
    ----------
    dest : path
        Where the capture was to go.
    frames : dict of role -> Frame
        The pictures that arrived.
    problems : list of str
        What went wrong, one line each.

    Returns
    -------
    Path
        The folder written.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    n, out = 1, dest.with_name(dest.name + INCOMPLETE_SUFFIX)
    while out.exists():
        n += 1
        out = dest.with_name(f"{dest.name}{INCOMPLETE_SUFFIX}-{n}")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=dest.parent))
    try:
        files = {}
        for role, frame in frames.items():
            name = f"{role}{frame.suffix}"
            _write_synced(tmp / name, frame.data)
            files[role] = _frame_meta(frame, name)
        doc = {
            "schema_version": CAPTURE_SCHEMA_VERSION,
            "created": _dt.datetime.now(_dt.UTC).isoformat(),
            "capture_was_to_be": str(dest),
            "problems": list(problems),
            "frames": files,
            "note": (
                "not a capture: one camera failed, so these pictures are no stereo pair; retake"
            ),
        }
        _write_synced(tmp / INCOMPLETE_NOTE, json.dumps(doc, indent=2).encode())
        _fsync_dir(tmp)
        for p in tmp.iterdir():
            p.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
        os.rename(tmp, out)
        _fsync_dir(dest.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
