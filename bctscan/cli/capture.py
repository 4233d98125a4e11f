"""``bctscan capture``: one stereo shot from the rig into a new capture folder.

The folder is the one the desktop app writes (``capture.json``, ``rig.json``, the left and
right files exactly as the cameras delivered them, optional side view; the virtual rig adds its
ground truth), written atomically. Before shooting, every camera is set to the profile's
settings and read back; after, the two cameras' trigger and file times are checked against the
profile's skew limit. Exit 1 when that check fails (the capture is kept: retake), 3 when the
capture could not be taken (nothing written; what did arrive is kept beside it).
"""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan capture`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "capture", help="take one stereo shot with the rig into a new capture folder"
    )
    p.add_argument(
        "--rig",
        help="rig profile (default: $BCTSCAN_RIG or rig.json in the user configuration folder)",
    )
    p.add_argument(
        "-o", "--output", required=True, help="capture folder to create (must not exist)"
    )
    p.add_argument(
        "--calibration-id", help="id of the stereo calibration in force, recorded with the capture"
    )
    p.add_argument(
        "--keep-settings",
        action="store_true",
        help="do not set the cameras from the profile (their settings are still read and recorded)",
    )
    p.add_argument(
        "--scene", default="default", help="virtual rig only: scene name or file (default: default)"
    )
    p.add_argument(
        "--scale",
        type=float,
        default=0.5,
        help="virtual rig only: image size factor (default 0.5, as the app)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def _say(args, text: str) -> None:
    if not args.json:
        print(text, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan capture`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 done, 1 the cameras fired too far apart (the capture is kept:
        retake).

    Raises
    ------
    DeviceError
        If the capture could not be taken (exit code 3; see the module docstring).
    """
    from bctscan.cli.rig import close_cameras, open_cli_rig
    from bctscan.errors import DeviceError
    from bctscan.rig._capture import capture_to_folder, missing_message

    report = open_cli_rig(args.rig, need_profile=False, scene=args.scene, scale=args.scale)
    rig = report.rig
    try:
        why = missing_message(rig, report.notes)
        if why:
            raise DeviceError(f"cannot capture: {why}")
        trig = rig.profile.trigger
        note = getattr(rig.projector, "note", "")
        if note:
            _say(args, f"projector: {note}")
        for n in report.notes:
            _say(args, f"note: {n}")

        def armed():
            msg = (
                "both cameras armed: press the wired release now "
                f"(waiting {trig.wired_timeout_s:g} s)"
            )
            print(msg, file=sys.stderr if args.json else sys.stdout, flush=True)

        if not args.keep_settings:
            _say(args, "setting the cameras from the profile ...")
        result = capture_to_folder(
            rig,
            args.output,
            meta={
                "calibration_id": args.calibration_id,
                "visit_id": None,
                "app": "bctscan capture",
            },
            configure=not args.keep_settings,
            on_armed=armed,
        )
    finally:
        close_cameras(rig)
    if args.json:
        print(
            json.dumps(
                {
                    "folder": str(result.folder.path),
                    **result.qa(),
                    "settings": {r: rep.as_dict() for r, rep in result.settings.items()},
                },
                indent=2,
            )
        )
    else:
        for role, rep in result.settings.items():
            taken = [f"{r.setting}={r.value}" for r in rep.results if r.status == "set"]
            lack = rep.lacking()
            print(
                f"{role} camera ({rep.model}, serial {rep.serial}): set and read back "
                f"{', '.join(taken) or 'nothing'}"
                + (f"; model lacks {', '.join(lack)}" if lack else "")
            )
        for w in result.warnings:
            print(f"QA warning: {w}")
        t = result.timing
        for role in ("left", "right"):
            print(
                f"{role}: trigger {t.trigger_s[role]:.3f}, file {t.file_s[role]:.3f} "
                f"(+{(t.file_s[role] - t.trigger_s[role]) * 1000:.0f} ms)"
            )
        print(("QA ok: " if t.ok else "QA FAILED: ") + t.message)
        print(f"wrote {result.folder.path}")
    return 0 if result.ok else 1
