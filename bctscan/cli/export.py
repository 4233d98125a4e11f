"""``bctscan export``: convert a mesh to PLY, STL, OBJ or DICOM Encapsulated STL."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan export`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "export",
        help="write a mesh as PLY, STL, OBJ or DICOM Encapsulated STL (mm)",
        description="Write MESH (PLY, STL or OBJ, mm) to OUT; the format follows OUT's suffix: "
        ".ply (binary), .stl (binary), .obj, or .dcm (DICOM Encapsulated STL, needs "
        "bctscan[dicom] and --patient-id). Coordinates stay in mm in the scanner's "
        "frame (x right, y down, z forward) unless --y-up.",
    )
    p.add_argument("mesh", metavar="MESH", help="mesh to convert (PLY, STL or OBJ), mm")
    p.add_argument(
        "-o", "--output", required=True, metavar="OUT", help="OUT.ply, OUT.stl, OUT.obj or OUT.dcm"
    )
    p.add_argument(
        "--y-up",
        action="store_true",
        help="turn the mesh half a turn about x: y up, subject facing +z (x, y, z) -> (x, -y, -z)",
    )
    p.add_argument(
        "--patient-id",
        metavar="ID",
        help="study ID written as DICOM PatientID (required for .dcm; no other identity is"
        " written)",
    )
    p.add_argument(
        "--json", action="store_true", help="print what was written as one JSON document"
    )
    from bctscan.cli.assess import add_unit_argument

    add_unit_argument(p)  # OUT is always in mm
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan export`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.cli.assess import load_mesh
    from bctscan.errors import InputError
    from bctscan.report import MESH_FORMATS, export_mesh

    out = Path(args.output)
    fmt = MESH_FORMATS.get(out.suffix.lower())
    if fmt is None:
        raise InputError(f"cannot export to {out}: use a .ply, .stl, .obj or .dcm file name")
    if fmt == "dcm" and not args.patient_id:
        raise InputError(
            f"cannot export {out}: DICOM needs the patient's study ID; add --patient-id ID"
        )
    if not out.parent.is_dir():
        raise InputError(f"cannot export to {out}: folder {out.parent} does not exist")
    vertices, faces = load_mesh(args.mesh, args.unit)
    if faces is None and fmt in ("stl", "dcm"):
        raise InputError(
            f"mesh {args.mesh} has no triangles; STL and DICOM need a triangle mesh (export .ply)"
        )
    export_mesh(
        out, vertices, faces, y_up=args.y_up, patient_id=args.patient_id if fmt == "dcm" else None
    )
    n_f = 0 if faces is None else len(faces)
    if args.json:
        import json

        print(
            json.dumps(
                {
                    "output": str(out),
                    "format": fmt,
                    "vertices": len(vertices),
                    "triangles": n_f,
                    "units": "mm",
                    "y_up": bool(args.y_up),
                }
            )
        )
    else:
        print(
            f"wrote {out} ({fmt}, {len(vertices)} vertices, {n_f} triangles, mm"
            f"{', y up' if args.y_up else ''})"
        )
    return 0
