"""``bctscan store export`` and ``import``: a study's patients as one zip, and back."""

from __future__ import annotations

import argparse

from bctscan.cli.store._helpers import (
    _patient,
    _say,
    _session,
)


def cmd_export(args: argparse.Namespace) -> int:
    """Run ``bctscan store export``: write a zip of some or all patients.

    De-identified unless ``--identified`` (admin).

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
        pats = [_patient(study, ref) for ref in args.patient] if args.patient else None
        s = study.export(
            args.output,
            patients=pats,
            identified=args.identified,
            include_trashed=args.include_trashed,
            include_notes=args.include_notes,
        )
        _say(
            args,
            f"wrote {s.path}: {s.patients} patients, {s.visits} visits, {s.captures} captures, "
            f"{s.reconstructions} reconstructions, {s.files} files, "
            f"{'IDENTIFIED' if s.identified else 'de-identified'}",
            export=s,
        )
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """Run ``bctscan store import``: import an export zip, keeping its IDs, and verify it.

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
        s = study.import_zip(args.zip)
        _say(
            args,
            f"imported {args.zip}: {s.patients} patients, {s.visits} visits, "
            f"{s.captures} captures, {s.reconstructions} reconstructions, "
            f"{s.calibrations} calibrations; {s.skipped} already present; "
            f"{s.files_verified} files verified",
            zip=args.zip,
            imported=s,
        )
    return 0
