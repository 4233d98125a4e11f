"""``bctscan store add-patient``, ``add-visit``, ``ingest``, ``trash`` and ``restore``: records."""

from __future__ import annotations

import argparse
import json

from bctscan.cli.store._helpers import (
    _patient,
    _say,
    _session,
)
from bctscan.errors import StoreError


def cmd_add_patient(args: argparse.Namespace) -> int:
    """Run ``bctscan store add-patient``: create a patient by study ID; prints its id.

    An existing study ID gives the existing patient.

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
    bctscan.errors.InputError
        The study ID breaks the rule (:func:`bctscan.store.check_study_id`), in the words
        the Study API uses; refused before any password is asked for.
    """
    from bctscan.store import check_study_id

    check_study_id(args.study_id)  # refused before the password is asked for
    with _session(args) as study:
        p = study.find_or_create_patient(args.study_id)
        _say(args, p.id, patient=p)
    return 0


def cmd_add_visit(args: argparse.Namespace) -> int:
    """Run ``bctscan store add-visit``: create a visit for a patient; prints its id.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _session(args) as study:
        v = study.add_visit(_patient(study, args.study_id), args.kind, args.date, notes=args.notes)
        _say(args, v.id, visit=v)
    return 0


def cmd_ingest(args: argparse.Namespace) -> int:
    """Run ``bctscan store ingest``: copy a capture folder into the archive for a visit.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (prints the capture id; a failure raises).

    Raises
    ------
    bctscan.errors.StoreError
        ``--qa`` is not a JSON object, or the capture is refused (see
        :meth:`bctscan.store.Study.add_capture`).
    """
    qa = {}
    if args.qa:
        try:
            qa = json.loads(args.qa)
        except ValueError:
            raise StoreError(f"--qa {args.qa!r} is not a JSON object") from None
        if not isinstance(qa, dict):
            raise StoreError(f"--qa {args.qa!r} is not a JSON object")
    with _session(args) as study:
        c = study.add_capture(args.visit, folder=args.folder, qa=qa)
        _say(args, c.id, capture=c)
    return 0


def _trash_or_restore(args, restore: bool) -> int:
    with _session(args) as study:
        ident = _patient(study, args.id).id if args.kind == "patient" else args.id
        (study.restore if restore else study.trash)(ident, kind=args.kind)
        _say(
            args,
            f"{'restored' if restore else 'moved to the trash'}: {args.kind} {args.id}",
            **{"restored" if restore else "trashed": {"kind": args.kind, "id": ident}},
        )
    return 0


def cmd_trash(args: argparse.Namespace) -> int:
    """Run ``bctscan store trash``: move an item to the trash (reversible).

    The item is a patient, visit, capture, reconstruction or calibration;
    ``bctscan store restore`` brings it back.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    return _trash_or_restore(args, False)


def cmd_restore(args: argparse.Namespace) -> int:
    """Run ``bctscan store restore``: take an item out of the trash.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    return _trash_or_restore(args, True)
