"""``bctscan measure``: landmarks, breast volumes, asymmetry, distances and pBRA of a torso mesh."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan measure`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "measure",
        help="landmarks, breast volumes, asymmetry, distances and pBRA of a torso mesh",
        description="Propose the landmarks (sternal notch, nipples, inframammary folds, midline "
        "plane) from MESH's surface, then measure each breast's volume (closed by a "
        "chest-wall plane), the left/right asymmetry (mirror across the midline, "
        "register, distances), landmark distances and pBRA. Sides are the patient's: "
        "for a camera facing her, her left is on the image's right (+x).",
    )
    p.add_argument("mesh", metavar="MESH", help="torso mesh (PLY, STL or OBJ), mm")
    p.add_argument(
        "--landmarks",
        metavar="FILE",
        help="JSON with landmarks to use instead of the proposed ones (any of them, "
        "name -> [x, y, z] mm, and/or the midline)",
    )
    p.add_argument(
        "--save-landmarks",
        metavar="FILE",
        help="write the landmarks used as JSON (editable, for --landmarks)",
    )
    p.add_argument(
        "--treated", choices=["left", "right"], help="treated side: pBRA relative to the other side"
    )
    p.add_argument(
        "--y-up",
        action="store_true",
        help="MESH has y up and faces +z (default: the scanner's frame, y down, facing -z)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    from bctscan.cli.assess import add_unit_argument

    add_unit_argument(p)
    p.set_defaults(func=run)


def frame_args(y_up: bool):
    """The ``up`` and ``anterior`` keyword arguments of the landmark functions.

    Parameters
    ----------
    y_up : bool
        The mesh has y up and faces +z (``--y-up``); else the scanner's frame.

    Returns
    -------
    dict
        ``{"up": (3,) array, "anterior": (3,) array}``.
    """
    from bctscan.assess import CAMERA_FRAME, Y_UP_FRAME

    up, ant = Y_UP_FRAME if y_up else CAMERA_FRAME
    return {"up": up, "anterior": ant}


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan measure`` with its parsed arguments.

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
    from bctscan.assess._measures import measure_torso
    from bctscan.cli.assess import load_mesh
    from bctscan.errors import InputError

    vertices, faces = load_mesh(args.mesh, args.unit)
    if faces is None:
        raise InputError(f"mesh {args.mesh} has no triangles; measuring needs a surface mesh")
    overrides = read_landmark_file(args.landmarks) if args.landmarks else None
    lm = landmarks_for(vertices, faces, overrides=overrides, **frame_args(args.y_up))
    res = measure_torso(vertices, faces, lm, treated=args.treated)
    if args.save_landmarks:
        lm.save(args.save_landmarks)
    if args.json:
        out = {"mesh": str(args.mesh), **res.as_dict()}
        if args.treated:
            out["treated"] = args.treated
        print(json.dumps(out))
    else:
        print(f"{args.mesh}")
        print(res.format())
        if args.save_landmarks:
            print(f"landmarks written to {args.save_landmarks}")
    return 0
