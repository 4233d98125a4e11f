"""``bctscan report``: the one-page visit report (PDF) of a visit in the study store.

When the visit has a capture but no stored result yet, the capture is reconstructed first and
the result stored with it (under its key: reprocessing never overwrites history). The
measures use the landmarks stored with the visit when there are any, else the proposed ones;
an earlier visit's surface, when the patient has one, gives the change since then
(:func:`bctscan.clinic.visit_report`, which the app calls too).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from bctscan.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan report`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "report",
        help="one-page visit report (PDF): photograph, surface with landmarks, measures, change",
        description="Write the clinic's one-page report of a visit: study ID, date, operator, the "
        "front photograph, the surface from the front and the side with its landmarks, breast "
        "volumes with their repeatability, distances, asymmetry, pBRA and the change since "
        "the patient's previous scan. Reconstructs and stores the visit's result first when "
        "it has a capture but no result.",
    )
    p.add_argument(
        "--store",
        help="study folder or database URL (default: $BCTSCAN_STORE or the user data folder)",
    )
    p.add_argument("--archive", help="archive folder (PostgreSQL studies)")
    p.add_argument(
        "--user",
        default=os.environ.get("BCTSCAN_USER"),
        help="operator to log in as (default: $BCTSCAN_USER); password from $BCTSCAN_PASSWORD or"
        " a prompt",
    )
    p.add_argument(
        "--visit", required=True, metavar="ID", help="the visit's ID ('bctscan store list')"
    )
    p.add_argument(
        "--calibration",
        "-c",
        metavar="FILE",
        help="stereo calibration JSON for a capture that has no result yet (default: the "
        "calibration stored with the capture)",
    )
    p.add_argument(
        "--treated",
        choices=["left", "right"],
        help="treated side (pBRA and registration use the other)",
    )
    p.add_argument("-o", "--output", required=True, help="PDF file to write")
    p.add_argument("--png", metavar="FILE", help="also write the page as PNG")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (IDs, measures, change)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan report`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.cli.store import _session
    from bctscan.clinic import visit_report

    out = Path(args.output)
    if out.suffix.lower() != ".pdf":
        raise InputError(f"output {out} must end in .pdf")
    if args.png and Path(args.png).suffix.lower() != ".png":
        raise InputError(f"--png {args.png} must end in .png")
    if args.calibration and not Path(args.calibration).is_file():
        raise InputError(f"calibration {args.calibration} does not exist")
    study = _session(args)
    try:
        rep = visit_report(
            study, args.visit, out, calibration=args.calibration, treated=args.treated, png=args.png
        )
    finally:
        study.close()
    if args.json:
        print(json.dumps(rep.as_dict()))
    else:
        m = rep.measures
        print(f"visit report for {rep.study_id}, visit {rep.visit_id}: {rep.path}")
        if rep.reconstructed:
            print(f"  reconstructed the capture and stored the result {rep.reconstruction_id}")
        print(
            f"  breast volume right {m.volume_ml['right']:.0f} ml,"
            f" left {m.volume_ml['left']:.0f} ml; "
            f"pBRA {m.pbra:.1f} %; landmarks {rep.landmarks_source}"
        )
        if rep.followup is not None:
            for s in ("right", "left"):
                c = rep.followup.sides[s]
                verdict = (
                    "within measurement error"
                    if c.volume_within_error
                    else f"{c.volume_change_ml:+.0f} ml"
                )
                print(f"  change since visit {rep.previous_visit_id}, {s}: {verdict}")
        if args.png:
            print(f"  page as PNG: {args.png}")
    return 0
