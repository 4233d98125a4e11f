"""The immutable, content-addressed file archive beside the study database.

Layout::

    ARCHIVE/
      captures/ab/<sha256 of capture.json>/    a capture folder (bctscan.rig._capture_folder)
      results/cd/<result key>/                 mesh.ply + result.json
      calibrations/ef/<sha256>/                calibration.json
      .pending/<token>.lock, <token>.json      one per save in progress (locked by its writer)
      .staging/<token>/                        files being written for that save
      lost+found/                              complete folders of saves interrupted before
                                               their database row committed

Every save goes through :class:`Put`: a lock file is taken (``flock``, released by the kernel
when the writer dies, even by SIGKILL), the files are written and fsynced under
``.staging/<token>``, an intent naming the final folder is recorded, the folder is renamed
into place in one step and its parent fsynced; only then does the caller commit the database
row. :meth:`Archive.recover` finishes the job for writers that died: staging leftovers are
removed (they were never visible), a placed folder that the database does not reference is
moved to ``lost+found`` (it was never reported saved). Names are checksums and keys, never a
patient's identity.

Two saves of the same content share one folder. Every save records its intent for a final
folder *before* it looks at it, whether it renames its own copy there or reuses the folder
already in place, and it does both under the archive's placement lock
(the study's lock). Recovery moves a folder to ``lost+found`` only under that
same lock, and only after checking again, just before the move, that neither the database
nor the intent of any live save names it: a folder that a committed or in-flight save
references is never moved.

One module (over 500 lines) on purpose: the save protocol (lock, stage, intent, rename,
recover) is one set of invariants that must be read, and changed, together.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import json
import os
import posixpath
import re
import shutil
import stat
import sys
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeGuard

from bctscan.errors import StoreError
from bctscan.rig._capture_folder import _fsync_dir, sha256_bytes, sha256_file

#: Windows semantics: a file cannot be renamed or deleted while it is open (tests patch this).
_WINDOWS = os.name == "nt"
KINDS = ("captures", "results", "calibrations")
PENDING = ".pending"
STAGING = ".staging"
LOST = "lost+found"
PLACEMENT_MUTEX = "placement.mutex"

if sys.platform != "win32":  # POSIX
    import fcntl

    def _try_lock(fd: int) -> bool:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except OSError:
            return False

    def _lock(fd: int) -> None:
        fcntl.flock(fd, fcntl.LOCK_EX)

else:  # pragma: no cover - Windows
    import msvcrt

    def _try_lock(fd: int) -> bool:
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
            return True
        except OSError:
            return False

    def _lock(fd: int) -> None:
        msvcrt.locking(fd, msvcrt.LK_LOCK, 1)


def _unlink_quietly(path: Path) -> None:
    """Delete ``path`` if it is there and nobody holds it open (Windows refuses then)."""
    with contextlib.suppress(OSError):
        path.unlink(missing_ok=True)


def os_error(exc: OSError, what: str, where: Path | str) -> StoreError:
    """Turn an OSError at the archive boundary into a StoreError that says what to do.

    Parameters
    ----------
    exc : OSError
        The error; its ``errno`` picks the message (disk full, no permission, other).
    what : str
        What was being saved (``"the capture"``, say).
    where : pathlib.Path or str
        The folder being written to.

    Returns
    -------
    bctscan.errors.StoreError
        The error to raise (``from None``); this function raises nothing itself.
    """
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return StoreError(
            f"cannot save {what}: the disk holding {where} is full; free some space and "
            f"save again (nothing was saved, nothing already stored was touched)"
        )
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return StoreError(
            f"cannot save {what}: no permission to write in {where}; check the folder's "
            f"permissions or choose another study location"
        )
    return StoreError(f"cannot save {what} in {where}: {exc.strerror or exc}")


def write_synced(path: Path, data: bytes, *, read_only: bool = True) -> None:
    """Write a new file, fsync it, optionally make it read-only.

    Parameters
    ----------
    path : pathlib.Path
        The file to create; its folders are made if missing.
    data : bytes
        The content.
    read_only : bool, default True
        Make the file read-only (for user, group and others) once written.

    Raises
    ------
    FileExistsError
        ``path`` already exists: files are never overwritten.
    OSError
        The file cannot be written (the caller turns it into a StoreError with
        :func:`os_error`).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "xb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    if read_only:
        path.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)


def fsync_tree(root: Path) -> None:
    """Flush every directory under and including ``root`` to disk (fsync).

    Files are fsynced when written (:func:`write_synced`); this makes their names durable.

    Parameters
    ----------
    root : pathlib.Path
        The folder tree.
    """
    for p in sorted(root.rglob("*"), reverse=True):
        if p.is_dir():
            _fsync_dir(p)
    _fsync_dir(root)


def tree_checksums(root: Path) -> dict[str, str]:
    """Compute the checksum of every file under ``root``.

    Parameters
    ----------
    root : pathlib.Path
        The folder tree.

    Returns
    -------
    dict of str -> str
        ``{relative posix path: sha256 hex digest}``, in path order.
    """
    return {
        p.relative_to(root).as_posix(): sha256_file(p)
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _rmtree(path: Path) -> None:
    def onerror(func, p, exc_info):  # read-only files in read-only dirs
        try:
            os.chmod(os.path.dirname(p), stat.S_IRWXU)
            os.chmod(p, stat.S_IRWXU)
            func(p)
        except OSError:
            pass

    if path.exists():
        shutil.rmtree(path, onerror=onerror)


_HEX64 = re.compile(r"[0-9a-f]{64}")


def is_content_address(name: object) -> TypeGuard[str]:
    """Tell whether ``name`` is a SHA-256 hex digest (the only names the archive gives folders).

    Parameters
    ----------
    name : object
        The candidate name.

    Returns
    -------
    bool
        True for a string of exactly 64 lower-case hex digits.
    """
    return isinstance(name, str) and _HEX64.fullmatch(name) is not None


def safe_relpath(path: object, what: str) -> str:
    """Check that ``path`` is a plain relative POSIX path that stays inside its folder.

    Refused: absolute paths, drive letters, backslashes, ``..`` or ``.`` components, empty
    components, control characters, and anything that normalises to something else.

    Parameters
    ----------
    path : object
        The path to check (from an imported file, say).
    what : str
        Where the path comes from, for the message.

    Returns
    -------
    str
        ``path`` itself, when it is safe.

    Raises
    ------
    StoreError
        Naming ``what`` (e.g. the zip entry) and the path.
    """
    if not isinstance(path, str) or not path:
        raise StoreError(f"{what}: {path!r} is not a file path; nothing was imported")
    bad = (
        path.startswith(("/", "\\"))
        or "\\" in path
        or re.match(r"^[A-Za-z]:", path) is not None
        or any(ord(ch) < 32 for ch in path)
        or posixpath.normpath(path) != path
        or any(part in ("", ".", "..") for part in path.split("/"))
    )
    if bad:
        raise StoreError(
            f"{what}: unsafe path {path!r} (absolute, '..' or not normalised); nothing was imported"
        )
    return path


@dataclass
class Recovery:
    """What :meth:`Archive.recover` found and did."""

    staging_removed: int = 0  #: staged saves that never became visible, removed
    moved_to_lost_found: list[str] = field(default_factory=list)  #: placed, never committed
    completed: int = 0  #: committed saves whose bookkeeping was finished
    in_progress: int = 0  #: saves of live writers, left alone

    def __bool__(self) -> bool:
        return bool(self.staging_removed or self.moved_to_lost_found or self.completed)


class Archive:
    """The folder tree holding a study's files (see module docstring).

    Parameters
    ----------
    root : str or pathlib.Path
        The archive folder.
    store_lock : callable, optional
        A factory of the study's lock (a context manager), taken to place folders and to
        decide whether recovery may move one; default: a lock file in ``.pending``.
    """

    def __init__(
        self,
        root: str | Path,
        *,
        store_lock: Callable[[], contextlib.AbstractContextManager] | None = None,
    ) -> None:
        self.root = Path(root)
        #: the study's lock (a context manager factory), taken to place folders and to
        #: decide whether recovery may move one; default: a lock file in ``.pending``
        self._store_lock = store_lock

    def ensure(self) -> None:
        """Create the archive's folders that are missing.

        Raises
        ------
        bctscan.errors.StoreError
            A folder cannot be created (a full disk, no permission).
        """
        try:
            for d in (*KINDS, PENDING, STAGING, LOST):
                (self.root / d).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise os_error(exc, "the study archive", self.root) from None

    def path(self, kind: str, name: str) -> Path:
        """Final folder of an archived item: ``ARCHIVE/kind/na/name``.

        ``name`` must be a content address (64 lower-case hex digits): nothing else, in
        particular no path from an imported file, ever becomes a folder name.

        Parameters
        ----------
        kind : {"captures", "results", "calibrations"}
            The kind of item.
        name : str
            Its content address (a SHA-256 or result key).

        Returns
        -------
        pathlib.Path
            The folder (it need not exist).

        Raises
        ------
        bctscan.errors.StoreError
            ``name`` is not a content address.
        """
        assert kind in KINDS, kind
        if not is_content_address(name):
            raise StoreError(
                f"{name!r} is not a content address (64 hex digits); refusing to use it as a folder"
            )
        return self.root / kind / name[:2] / name

    def put(self, what: str) -> Put:
        """Start a save into the archive (use the result as a context manager).

        Parameters
        ----------
        what : str
            The kind of item, for messages (``"capture"``, say).

        Returns
        -------
        Put
            The save, not yet entered.
        """
        return Put(self, what)

    # -- recovery ------------------------------------------------------------------------
    def recover(self, is_referenced: Callable[[str, str], bool]) -> Recovery:
        """Finish or undo the saves of writers that died (see module docstring).

        Saves whose writer still holds its lock are left alone.

        Parameters
        ----------
        is_referenced : callable
            ``is_referenced(kind, name) -> bool``: whether the database references the
            final folder ``kind/name`` (its save committed).

        Returns
        -------
        Recovery
            What was found and done; false when there was nothing to do.
        """
        rec = Recovery()
        pending = self.root / PENDING
        if not pending.is_dir():
            return rec
        live = set()
        for lock_path in sorted(pending.glob("*.lock")):
            token = lock_path.stem
            try:
                fd = os.open(lock_path, os.O_RDWR)
            except FileNotFoundError:
                continue
            try:
                if not _try_lock(fd):
                    rec.in_progress += 1
                    live.add(token)
                    continue
                self._settle(token, is_referenced, rec)
                if not _WINDOWS:  # POSIX: removed while still locked
                    lock_path.unlink(missing_ok=True)
            finally:
                os.close(fd)
            if _WINDOWS:  # an open file cannot be deleted there: removed once closed
                _unlink_quietly(lock_path)
        # staging folders whose lock file is gone: leftovers of a writer that died after
        # deleting its lock (cannot happen in the order Put uses) or of a foreign copy
        staging = self.root / STAGING
        if staging.is_dir():
            for d in staging.iterdir():
                if d.name not in live and not (pending / f"{d.name}.lock").exists():
                    _rmtree(d)
                    rec.staging_removed += 1
        for j in pending.glob("*.json"):
            if not (pending / f"{j.stem}.lock").exists():
                j.unlink(missing_ok=True)
        for t in pending.glob("*.locking"):
            try:
                # a live writer may not have locked it yet: it then finds it gone and
                # starts again under a new name (Put.__enter__)
                fd = os.open(t, os.O_RDWR)
            except FileNotFoundError:
                continue
            try:
                stale = _try_lock(fd)
                if stale and not _WINDOWS:
                    t.unlink(missing_ok=True)
            finally:
                os.close(fd)
            if stale and _WINDOWS:
                _unlink_quietly(t)
        for t in pending.glob("*.tmp"):
            if not (pending / f"{t.name.split('.')[0]}.lock").exists():
                t.unlink(missing_ok=True)
        return rec

    def _settle(self, token: str, is_referenced, rec: Recovery) -> None:
        pending = self.root / PENDING
        intent_path = pending / f"{token}.json"
        targets = _read_targets(intent_path)
        if targets:
            with self.placement_lock():
                for t in targets:
                    kind, name = t.get("kind"), t.get("name")
                    if not isinstance(kind, str) or kind not in KINDS:
                        continue
                    if not is_content_address(name):
                        continue
                    final = self.path(kind, name)
                    # checked again under the placement lock, just before any move: no
                    # save can start reusing the folder while this runs
                    if is_referenced(kind, name):
                        rec.completed += 1
                    elif final.exists() and (kind, name) not in self.live_targets(exclude=token):
                        self._to_lost_found(final, kind, name)
                        rec.moved_to_lost_found.append(f"{kind}/{name}")
        stage = self.root / STAGING / token
        if stage.exists():
            _rmtree(stage)
            rec.staging_removed += 1
        intent_path.unlink(missing_ok=True)

    def live_targets(self, *, exclude: str | None = None) -> set[tuple[str, str]]:
        """List the final folders that a live save (its lock held) intends to place or reuse.

        Parameters
        ----------
        exclude : str, optional
            A save's token to leave out (the save being settled).

        Returns
        -------
        set of (str, str)
            ``(kind, name)`` of each such folder.
        """
        out: set[tuple[str, str]] = set()
        pending = self.root / PENDING
        for lock_path in pending.glob("*.lock"):
            token = lock_path.stem
            if token == exclude:
                continue
            try:
                fd = os.open(lock_path, os.O_RDWR)
            except FileNotFoundError:
                continue
            try:
                if _try_lock(fd):
                    continue  # its writer is gone: not live
            finally:
                os.close(fd)
            for t in _read_targets(pending / f"{token}.json"):
                kind, name = t.get("kind"), t.get("name")
                if isinstance(kind, str) and isinstance(name, str):
                    out.add((kind, name))
        return out

    @contextlib.contextmanager
    def placement_lock(self):
        """Hold the lock under which folders are placed, reused, or moved by recovery.

        Held while a save places or reuses a final folder, and while recovery decides
        whether to move one: the two never interleave. The study's lock (an ``flock`` beside
        the SQLite file, an advisory lock for PostgreSQL; freed if the holder dies).

        Yields
        ------
        None
            While the lock is held.
        """
        if self._store_lock is not None:
            with self._store_lock():
                yield
            return
        path = self.root / PENDING / PLACEMENT_MUTEX
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            _lock(fd)
            yield
        finally:
            os.close(fd)

    def _to_lost_found(self, final: Path, kind: str, name: str) -> None:
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
        dest = self.root / LOST / f"{kind}-{name}-{stamp}-{uuid.uuid4().hex[:6]}"
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.rename(final, dest)
        _fsync_dir(dest.parent)
        _fsync_dir(final.parent)

    # -- scanning ----------------------------------------------------------------------
    def items(self, kind: str) -> list[tuple[str, Path]]:
        """List every entry under ``kind/`` (for verify's "extra" check).

        Parameters
        ----------
        kind : {"captures", "results", "calibrations"}
            The kind of item.

        Returns
        -------
        list of (str, pathlib.Path)
            ``(name, path)`` of each item folder, and of any stray file, in name order;
            empty when the folder is missing.
        """
        out: list[tuple[str, Path]] = []
        base = self.root / kind
        if not base.is_dir():
            return out
        for shard in sorted(base.iterdir()):
            if not shard.is_dir():
                out.append((shard.name, shard))
                continue
            for item in sorted(shard.iterdir()):
                out.append((item.name, item))
        return out

    def debris(self) -> list[str]:
        """List the leftovers of interrupted saves (not damage), in plain words.

        Returns
        -------
        list of str
            One line per staging folder and per folder in ``lost+found``.
        """
        out = []
        for d in sorted((self.root / STAGING).glob("*")) if (self.root / STAGING).is_dir() else []:
            out.append(f"{d}: staging folder of a save in progress or interrupted")
        for d in sorted((self.root / LOST).glob("*")) if (self.root / LOST).is_dir() else []:
            out.append(
                f"{d}: complete files of an interrupted save that never reached the "
                f"database (kept in lost+found, not part of the study)"
            )
        return out


class Put:
    """One save into the archive: stage, place, then the caller commits, then :meth:`done`.

    Use as a context manager::

        with archive.put("capture") as put:
            stage = put.stage            # write files under here (fsynced)
            final = put.place(stage / "capture", "captures", name)
            ... commit the database row ...
            put.done()                    # bookkeeping removed; skipped on error

    On an exception before :meth:`done`, the save is settled like a dead writer's: a placed
    folder that the database does not reference goes to lost+found.

    Parameters
    ----------
    archive : Archive
        The archive saved into.
    what : str
        The kind of item, for messages.
    """

    def __init__(self, archive: Archive, what: str) -> None:
        self.archive = archive
        self.what = what
        self.token = uuid.uuid4().hex
        self.is_referenced: Callable[[str, str], bool] = lambda kind, name: False
        self._fd: int | None = None
        self._done = False
        self._targets: list[dict] = []

    @property
    def _pending(self) -> Path:
        return self.archive.root / PENDING

    @property
    def stage(self) -> Path:
        """The folder to write this save's files under (``.staging/<token>``).

        Returns
        -------
        pathlib.Path
            The staging folder, created when the save is entered.
        """
        return self.archive.root / STAGING / self.token

    def __enter__(self) -> Put:
        try:
            self._pending.mkdir(parents=True, exist_ok=True)
            # locked under a temporary name, then renamed: nobody ever sees the lock file of
            # a live writer unlocked (and mistakes the writer for a dead one). Recovery may
            # remove the temporary file in the instant before it is locked: then start again
            if _WINDOWS:
                # an open file cannot be renamed on Windows, nor deleted: recovery cannot
                # remove a live writer's lock file there, so it is created under its name
                self._fd = os.open(
                    self._pending / f"{self.token}.lock", os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644
                )
                _lock(self._fd)
            for attempt in range(0 if _WINDOWS else 5):
                tmp = self._pending / f"{self.token}.locking"
                self._fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
                _lock(self._fd)
                try:
                    os.rename(tmp, self._pending / f"{self.token}.lock")
                    break
                except FileNotFoundError:
                    self._release()
                    self.token = uuid.uuid4().hex
                    if attempt == 4:
                        raise
            self.stage.mkdir(parents=True)
        except OSError as exc:
            self._release()
            raise os_error(exc, self.what, self.archive.root) from None
        return self

    def _write_intent(self) -> None:
        tmp = self._pending / f"{self.token}.json.tmp"
        with open(tmp, "wb") as fh:
            fh.write(json.dumps({"targets": self._targets}).encode())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self._pending / f"{self.token}.json")
        _fsync_dir(self._pending)

    def place(self, src: Path, kind: str, name: str, *, synced: bool = False) -> Path:
        """Rename the complete folder ``src`` to its final place.

        May be called several times for one save, e.g. an import; all are settled together.

        If the final folder already exists with the same files (the same content saved
        twice), the staged copy is dropped and the existing folder is used. Either way the
        intent is recorded first, durably, under the placement lock, so that recovery of
        another save never moves the folder this save is about to reference.

        Parameters
        ----------
        src : pathlib.Path
            The complete folder, under :attr:`stage`.
        kind : {"captures", "results", "calibrations"}
            The kind of item.
        name : str
            Its content address.
        synced : bool, default False
            Its files *and folders* are already fsynced (as :func:`write_capture` leaves
            them); otherwise the folders are fsynced here.

        Returns
        -------
        pathlib.Path
            The final folder (``Archive.path(kind, name)``).

        Raises
        ------
        StoreError
            The disk is full, no permission, ``name`` is not a content address, or the
            existing folder holds other files.
        """
        final = self.archive.path(kind, name)
        try:
            if not synced:
                fsync_tree(src)
            if not final.parent.is_dir():
                final.parent.mkdir(parents=True, exist_ok=True)
                _fsync_dir(final.parent.parent)
            with self.archive.placement_lock():
                # the intent is durable before the folder is looked at: recovery, which
                # decides under the same lock, always sees that this save needs it
                target = {"kind": kind, "name": name, "placed": True, "created": False}
                self._targets.append(target)
                self._write_intent()
                if final.exists():
                    if tree_checksums(final) != tree_checksums(src):
                        raise StoreError(
                            f"archive folder {final} exists with different files; it was altered "
                            f"outside bctscan: run 'bctscan store verify'"
                        )
                    target["reused"] = True
                    self._write_intent()
                    return final
                os.rename(src, final)
                target["created"] = True
                self._write_intent()
                _fsync_dir(final.parent)
        except OSError as exc:
            raise os_error(exc, self.what, self.archive.root) from None
        return final

    def done(self) -> None:
        """The database row committed: drop the bookkeeping."""
        self._done = True
        try:
            (self._pending / f"{self.token}.json").unlink(missing_ok=True)
            _rmtree(self.stage)
            if _WINDOWS:
                self._release()  # closed before it can be deleted
            (self._pending / f"{self.token}.lock").unlink(missing_ok=True)
        except OSError:
            pass  # recover() finishes it; the save itself is complete
        self._release()

    def _release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __exit__(self, et, ev, tb) -> None:
        if self._done:
            return
        try:
            rec = Recovery()
            self.archive._settle(self.token, self.is_referenced, rec)
            if _WINDOWS:
                self._release()  # closed before it can be deleted
            (self._pending / f"{self.token}.lock").unlink(missing_ok=True)
        except Exception:  # noqa: BLE001 - e.g. the database is unreachable: left for recover()
            pass
        finally:
            self._release()


def _read_targets(intent_path: Path) -> list[dict]:
    """The targets an intent file records (none if it is missing or unreadable)."""
    try:
        targets = json.loads(intent_path.read_text()).get("targets", [])
    except (OSError, ValueError, AttributeError):
        return []
    return [t for t in targets if isinstance(t, dict)] if isinstance(targets, list) else []


def checksum_ok(path: Path, digest: str) -> bool:
    """Tell whether a file exists and has the given checksum.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    digest : str
        The expected SHA-256 hex digest.

    Returns
    -------
    bool
        True if ``path`` is a file whose SHA-256 is ``digest``.
    """
    return path.is_file() and sha256_file(path) == digest


__all__ = ["Archive", "Put", "Recovery", "write_synced", "sha256_bytes", "sha256_file"]
