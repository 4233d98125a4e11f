"""``bctscan reconstruct``: a stereo pair of stripe images -> a surface mesh (PLY, mm)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bctscan.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan reconstruct`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "reconstruct",
        help="reconstruct the torso surface from a stereo pair of stripe images",
        description="Stripe stereo reconstruction (bias correction, FFT high-pass, Gabor, "
        "rectification, landmark, sub-pixel stripe edges labelled from the landmark, "
        "triangulation, Gottlieb-Shu filter, mesh). Writes the surface as PLY in millimetres in "
        "the ORIGINAL left camera frame (OpenCV: x right, y down, z forward). Nothing is written "
        "if the pair cannot be reconstructed.",
    )
    p.add_argument("left", help="left image (JPEG/PNG/TIFF, 8/16 bit, colour or grey)")
    p.add_argument("right", help="right image")
    p.add_argument(
        "--calibration", "-c", required=True, help="stereo calibration JSON ('bctscan calibrate')"
    )
    p.add_argument("-o", "--output", required=True, help="PLY file to write")
    p.add_argument("--params", help="reconstruction parameters (JSON or YAML)")
    p.add_argument("--debug", metavar="DIR", help="write each stage's image into DIR as PNG")
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (points, triangles, seconds, timings, qa)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan reconstruct`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.calib import StereoCalibration
    from bctscan.io import write_image
    from bctscan.recon import ReconstructionParams, reconstruct_files

    out = Path(args.output)
    if out.suffix.lower() != ".ply":
        raise InputError(f"output {out} must end in .ply")
    if out.is_dir():
        raise InputError(f"output {out} is a folder; give a .ply file name")
    calib = StereoCalibration.load(args.calibration)
    params = ReconstructionParams.load(args.params) if args.params else None
    progress = None
    if not args.json and sys.stderr.isatty():

        def progress(stage: str, fraction: float) -> None:
            print(f"\r{int(100 * fraction):3d}% {stage:<14}", end="", file=sys.stderr, flush=True)

    rec = reconstruct_files(
        args.left, args.right, calib, params=params, progress=progress, debug=bool(args.debug)
    )
    if progress is not None:
        print(file=sys.stderr)
    rec.save_ply(out)
    if args.debug:
        d = Path(args.debug)
        for name, img in rec.debug.items():
            write_image(d / f"{name}.png", img)
    if args.json:
        print(json.dumps({"output": str(out), **rec.summary()}))
    else:
        qa = rec.qa
        print(
            f"wrote {out}: {rec.n_points} points, {rec.n_triangles} triangles in "
            f"{rec.timings.get('total', 0):.2f} s (landmark confidence "
            f"{qa['landmark_confidence_left']:.2f}/{qa['landmark_confidence_right']:.2f}, "
            f"{100 * qa['rows_matched_fraction']:.0f}% of rows matched)"
        )
        for w in qa.get("warnings", []):
            print(f"warning: {w}")
    return 0
