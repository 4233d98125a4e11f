"""``bctscan store init``, ``verify``, ``backup`` and ``purge``: the study as a whole."""

from __future__ import annotations

import argparse
import json

from bctscan.cli.store._helpers import (
    _open,
    _password,
    _patient,
    _say,
    _session,
)
from bctscan.errors import StoreError


# -- commands ----------------------------------------------------------------------------
def cmd_init(args: argparse.Namespace) -> int:
    """Run ``bctscan store init``: create a study and its first admin.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).

    Raises
    ------
    bctscan.errors.StoreError
        A study already exists there (nothing is asked or changed), or no password
        is given (no ``$BCTSCAN_PASSWORD`` and no terminal).
    """
    from bctscan.errors import StudyNotFoundError
    from bctscan.store import Study
    from bctscan.store._identity import key_path

    try:  # refuse an existing study before asking for anything
        existing = Study.open(args.store, archive=args.archive)
    except StudyNotFoundError:
        existing = None
    if existing is not None:
        existing.close()  # its location, never a password
        raise StoreError(
            f"a study already exists at {existing.location}; nothing was changed (use it "
            f"with --store, or choose an empty folder)"
        )
    pw = _password("BCTSCAN_PASSWORD", f"new password for admin {args.admin}: ", confirm=True)
    with Study.create(args.store, archive=args.archive) as study:
        study.add_operator(args.admin, pw, "admin")
        _say(
            args,
            f"created study {study.location}\n  archive {study.archive.root}\n"
            f"  admin {args.admin}\n"
            f"  identity key {key_path()} (keep it safe and apart from the study: without it "
            f"names cannot be read)",
            study=str(study.location),
            archive=str(study.archive.root),
            admin=args.admin,
            identity_key=str(key_path()),
        )
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    """Run ``bctscan store verify``: check every file of the study against its checksum.

    With ``--read-only`` the study is opened without writing anything.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0 when everything is intact, 1 when the report lists a problem.
    """
    from bctscan.store import Study

    opener = (
        (lambda: Study.open_read_only(args.store, archive=args.archive))
        if args.read_only
        else (lambda: _open(args))
    )
    with opener() as study:
        rep = study.verify(read_only=args.read_only)
        if args.json:
            print(
                json.dumps(
                    {
                        "ok": rep.ok,
                        "problems": rep.problems,
                        "debris": rep.debris,
                        "files_checked": rep.files_checked,
                        "captures": rep.captures,
                        "reconstructions": rep.reconstructions,
                        "calibrations": rep.calibrations,
                        "audit_rows": rep.audit_rows,
                        "audit_head": rep.audit_head,
                    },
                    indent=2,
                )
            )
        else:
            print(rep.format())
    return 0 if rep.ok else 1


def cmd_backup(args: argparse.Namespace) -> int:
    """Run ``bctscan store backup``: copy a SQLite study into a new folder, every file checked.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _open(args) as study:
        b = study.backup(args.output)
    _say(
        args,
        f"backed up {study.location} to {b.path}: {b.captures} captures, {b.reconstructions} "
        f"reconstructions, {b.calibrations} calibrations, {b.files} files ({b.bytes / 1e6:.1f} MB) "
        f"checked; check it with 'bctscan store verify --store {b.path}'",
        study=str(study.location),
        backup=b,
    )
    return 0


def cmd_purge(args: argparse.Namespace) -> int:
    """Run ``bctscan store purge``: delete a patient for good (consent withdrawn).

    What remains is a tombstone: a random id, when and by whom.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).

    Raises
    ------
    bctscan.errors.StoreError
        ``--yes`` is not given (nothing is deleted), or the purge is refused.
    """
    if not args.yes:
        raise StoreError(
            f"purging {args.study_id} deletes the patient, their visits, captures and results for "
            f"good; add --yes to confirm"
        )
    with _session(args) as study:
        t = study.purge_patient(_patient(study, args.study_id), reason=args.reason)
        text = (
            f"purged {args.study_id}: {t.visits} visits, {t.captures} captures, "
            f"{t.reconstructions} reconstructions, {t.folders} archive folders deleted; "
            f"tombstone {t.id}"
        )
        if not t.compacted:
            text += (
                "\nnote: another program has the study open; its write-ahead log still holds the "
                "deleted data and is emptied when the last program closes the study"
            )
        _say(args, text, study_id=args.study_id, purged=t)
    return 0
