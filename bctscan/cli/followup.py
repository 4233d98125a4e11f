"""``bctscan followup``: change between two visits' torso scans.

The scans are registered on the regions that should not change.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan followup`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "followup",
        help="change between two visits: signed distance map of the breasts and volume change"
        " per side",
        description="Register CURRENT onto PREVIOUS on the regions that should not change (upper "
        "chest, sternum, and the untreated breast with --treated), then the signed "
        "distance of the current breasts to the previous surface (> 0: outwards) and "
        "each breast's volume change on the previous visit's regions. Changes smaller "
        "than the method's repeatability are reported as within measurement error. "
        "Sides are the patient's (her left is on the image's right).",
    )
    p.add_argument("previous", metavar="PREVIOUS", help="earlier torso mesh (PLY, STL or OBJ), mm")
    p.add_argument("current", metavar="CURRENT", help="later torso mesh (PLY, STL or OBJ), mm")
    p.add_argument(
        "--treated",
        choices=["left", "right"],
        help="treated side (the other breast anchors the registration)",
    )
    p.add_argument(
        "--landmarks-previous",
        metavar="FILE",
        help="landmark overrides for PREVIOUS (JSON, see measure)",
    )
    p.add_argument(
        "--landmarks-current", metavar="FILE", help="landmark overrides for CURRENT (JSON)"
    )
    p.add_argument(
        "--plots", metavar="DIR", help="write change_map.png (signed change on the breasts)"
    )
    p.add_argument("--y-up", action="store_true", help="both meshes have y up and face +z")
    from bctscan.cli.assess import add_unit_argument

    add_unit_argument(p, what="both meshes")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan followup`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.assess import landmarks_for, read_landmark_file
    from bctscan.assess._followup import followup
    from bctscan.cli.assess import load_mesh
    from bctscan.cli.measure import frame_args
    from bctscan.errors import InputError

    meshes, lms = [], []
    for path, ov in (
        (args.previous, args.landmarks_previous),
        (args.current, args.landmarks_current),
    ):
        v, f = load_mesh(path, args.unit)
        if f is None:
            raise InputError(f"mesh {path} has no triangles; follow-up needs surface meshes")
        meshes.append((v, f))
        lms.append(
            landmarks_for(
                v, f, overrides=read_landmark_file(ov) if ov else None, **frame_args(args.y_up)
            )
        )
    (pv, pf), (cv, cf) = meshes
    res = followup(
        pv, pf, cv, cf, landmarks_previous=lms[0], landmarks_current=lms[1], treated=args.treated
    )
    plot = None
    if args.plots:
        from bctscan.report import plot_change_map

        out = Path(args.plots)
        out.mkdir(parents=True, exist_ok=True)
        plot = out / "change_map.png"
        plot_change_map(res, plot)
    if args.json:
        d = {"previous": str(args.previous), "current": str(args.current), **res.as_dict()}
        if plot:
            d["plots"] = str(args.plots)
        print(json.dumps(d))
    else:
        print(f"{args.current} against {args.previous}")
        print(res.format())
        if plot:
            print(f"change map in {plot}")
    return 0
