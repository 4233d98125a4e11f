"""``bctscan calibrate``: chessboard or ChArUco stereo calibration from two sets of image files."""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys
from pathlib import Path

from bctscan.calib import (
    DEFAULT_ALPHA,
    DEFAULT_MAX_RMS_PX,
    DEFAULT_MIN_VIEWS,
    MODELS,
    StereoCalibration,
    calibrate_charuco,
    calibrate_stereo,
    parse_charuco,
    write_opencv_yaml,
)
from bctscan.errors import InputError
from bctscan.io import IMAGE_SUFFIXES


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan calibrate`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "calibrate",
        help="stereo calibration from chessboard or ChArUco image pairs",
        description="Stereo calibration from chessboard or ChArUco photographs: finds the "
        "board's corners to sub-pixel precision, calibrates both cameras and their relative "
        "pose, computes the rectification, and writes it all (with the stereo RMS, per-view "
        "errors and the standard deviation of every parameter) as JSON. Pairs where the board is "
        "not found are dropped and named. A calibration that is clearly bad (too few pairs, RMS "
        "too high, focal length, principal point or baseline not determined by the views) is "
        "refused and nothing is written.",
    )
    p.add_argument(
        "--left",
        required=True,
        metavar="GLOB",
        help="left images, a quoted glob (e.g. 'calib/left_*.jpg'); JPEG/PNG/TIFF, or "
        "CR2/NEF/ARW/DNG with bctscan[raw]",
    )
    p.add_argument("--right", required=True, metavar="GLOB", help="right images, a quoted glob")
    p.add_argument(
        "--board",
        required=True,
        metavar="COLSxROWS|charuco:COLSxROWS:SQUARE:MARKER:DICT",
        help="chessboard: INNER corners per row x per column, as OpenCV's pattern size "
        "(9x6 for a board of 10x7 squares), with --square; ChArUco: "
        "charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT counting SQUARES as cv2.aruco.CharucoBoard "
        "does (e.g. charuco:25x18:7.5:5.6:DICT_5X5_1000); partial views are used, both board "
        "layouts (OpenCV before/after 4.6) are tried",
    )
    p.add_argument("--square", type=float, metavar="MM", help="chessboard square side, mm")
    p.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    p.add_argument(
        "--also-opencv",
        metavar="FILE.yml",
        help="also write the calibration as OpenCV FileStorage YAML (K1 D1 K2 D2 R T "
        "R1 R2 P1 P2 Q, image size)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    p.add_argument(
        "--max-rms",
        type=float,
        default=DEFAULT_MAX_RMS_PX,
        metavar="PX",
        help=f"refuse a stereo RMS above this (default {DEFAULT_MAX_RMS_PX:g} px)",
    )
    p.add_argument(
        "--min-views",
        type=int,
        default=DEFAULT_MIN_VIEWS,
        metavar="N",
        help=f"refuse with fewer usable pairs (default {DEFAULT_MIN_VIEWS})",
    )
    p.add_argument(
        "--model",
        choices=MODELS,
        default="standard",
        help="lens model: standard (5-term Brown-Conrady per camera) or opencv-sample "
        "(the model of OpenCV's stereo_calib sample)",
    )
    p.add_argument(
        "--alpha",
        type=float,
        default=DEFAULT_ALPHA,
        help="rectification alpha, 0 = only valid pixels .. 1 = all source pixels (default "
        f"{DEFAULT_ALPHA:g})",
    )
    p.set_defaults(func=run)


def parse_board(text: str) -> tuple[int, int]:
    """``"9x6"`` -> (9, 6): the chessboard's inner corners from ``--board``.

    Parameters
    ----------
    text : str
        ``COLSxROWS`` (``x``, ``X`` or ``×``).

    Returns
    -------
    (int, int)
        Columns and rows of inner corners, each at least 2.

    Raises
    ------
    InputError
        Not of that form, or a count below 2.
    """
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text or "")
    if not m:
        raise InputError(
            f"--board {text!r} is not COLSxROWS; give the INNER corner counts, e.g. 9x6"
        )
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 2 or rows < 2:
        raise InputError(f"--board {text}: each count must be at least 2 inner corners")
    return cols, rows


def expand(pattern: str, which: str) -> list[str]:
    """Expand a (quoted) glob to the image files it matches.

    Parameters
    ----------
    pattern : str
        The glob, ``~`` expanded.
    which : str
        ``"left"`` or ``"right"``: the option named in messages.

    Returns
    -------
    list of str
        The matching JPEG, PNG, TIFF and camera RAW files.

    Raises
    ------
    InputError
        Nothing matches, or no match is an image.
    """
    pattern = os.path.expanduser(pattern)
    paths = [p for p in glob.glob(pattern) if os.path.isfile(p)]
    if not paths:
        raise InputError(f"--{which} {pattern!r} matches no files")
    images = [p for p in paths if Path(p).suffix.lower() in IMAGE_SUFFIXES]
    if not images:
        raise InputError(f"--{which} {pattern!r} matches no JPEG, PNG, TIFF or camera RAW files")
    return images


def _pct(std, value) -> str:
    return "undetermined" if std is None else f"{std:.3g} ({100 * std / abs(value):.2g}%)"


def uncertainty_lines(cal: StereoCalibration) -> list[str]:
    """The parameters' standard deviations in words, one line per camera and one for the pose.

    Parameters
    ----------
    cal : StereoCalibration
        A calibration with its ``uncertainty`` record.

    Returns
    -------
    list of str
        Indented lines; empty when the calibration has no uncertainty record.
    """
    u = cal.uncertainty
    if not u:
        return []
    lines = []
    for name, K, D in (("left", cal.K1, cal.D1), ("right", cal.K2, cal.D2)):
        c = u[name]
        dist = ", ".join(
            f"{k} {D[i]:+.4f} +- {c[k]:.2g}"
            for i, k in enumerate(("k1", "k2", "p1", "p2", "k3"))
            if k in c and i < len(D) and c[k] is not None and c[k] > 0
        )
        lines.append(
            f"  {name}: fx {K[0, 0]:.1f} +- {_pct(c['fx'], K[0, 0])}, fy {K[1, 1]:.1f} +- "
            f"{_pct(c['fy'], K[1, 1])}, cx {K[0, 2]:.1f} +- {_pct(c['cx'], K[0, 2])}, cy "
            f"{K[1, 2]:.1f} +- "
            f"{_pct(c['cy'], K[1, 2])} px" + (f"; {dist}" if dist else "")
        )
    rot = u["rotation_deg"]
    rot_s = "undetermined" if None in rot else "/".join(f"{v:.2g}" for v in rot)
    lines.append(
        f"  baseline {cal.baseline_mm:.2f} +- {_pct(u['baseline_mm'], cal.baseline_mm)} mm, "
        f"rotation +- {rot_s} deg"
    )
    return lines


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan calibrate`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    charuco = args.board.strip().lower().startswith("charuco:")
    if charuco:
        spec = parse_charuco(args.board)
        if args.square is not None and args.square != spec.square_mm:
            raise InputError(
                f"--square {args.square:g} contradicts the ChArUco board's {spec.square_mm:g} mm; "
                "leave --square out (the board gives the sizes)"
            )
    else:
        cols, rows = parse_board(args.board)
        if args.square is None:
            raise InputError(
                "--square is missing: give the chessboard square side in mm (e.g. --square 25)"
            )
        if not args.square > 0:
            raise InputError(
                f"--square {args.square:g}: the square side must be a positive length in mm"
            )
    out = Path(args.output)
    if out.suffix.lower() != ".json":
        raise InputError(f"-o {out}: the calibration is written as JSON; name it *.json")
    also = Path(args.also_opencv) if args.also_opencv else None
    if also is not None and also.suffix.lower() not in (".yml", ".yaml"):
        raise InputError(f"--also-opencv {also}: the OpenCV file is YAML; name it *.yml")
    left = expand(args.left, "left")
    right = expand(args.right, "right")
    progress = None
    if not args.json and sys.stderr.isatty():

        def progress(stage: str, fraction: float) -> None:
            print(
                f"\r{stage}: {fraction:4.0%}",
                end="" if fraction < 1 else "\n",
                file=sys.stderr,
                flush=True,
            )

    common = dict(
        model=args.model, max_rms_px=args.max_rms, min_views=args.min_views, alpha=args.alpha
    )
    if charuco:
        cal = calibrate_charuco(left, right, spec, progress, **common)
    else:
        cal = calibrate_stereo(left, right, cols, rows, args.square, progress, **common)
    cal.save(out)
    if also is not None:
        write_opencv_yaml(cal, also)
    if args.json:
        doc = {
            "output": str(out),
            "id": cal.id,
            "rms_px": cal.rms_px,
            "views_used": cal.views_used,
            "views_rejected": cal.views_rejected,
            "per_view_rms_px": cal.per_view_rms_px,
            "image_size": list(cal.image_size),
            "baseline_mm": cal.baseline_mm,
            "board": cal.board,
            "model": cal.model,
            "rectified_row_error_px": cal.quality.get("rectified_row_error_px"),
            "uncertainty": cal.uncertainty,
            "opencv_yaml": str(also) if also is not None else None,
        }
        print(json.dumps(doc))
        return 0
    w, h = cal.image_size
    print(
        f"wrote {out}: stereo RMS {cal.rms_px:.3f} px from {len(cal.views_used)} pairs ({w}x{h}), "
        f"baseline {cal.baseline_mm:.1f} mm, rectified row error "
        f"{cal.quality['rectified_row_error_px']['mean']:.3f} px mean"
    )
    if cal.board.get("type") == "charuco":
        layout = (
            "legacy layout (OpenCV before 4.6)"
            if cal.board.get("legacy")
            else "current layout (OpenCV 4.6 and later)"
        )
        n = cal.quality.get("corners_per_view", [])
        print(
            f"ChArUco board {args.board.split(':', 1)[1]} detected in the {layout}; "
            f"{min(n) if n else 0}-{max(n) if n else 0} corners per pair"
        )
    lines = uncertainty_lines(cal)
    if lines:
        print("standard deviations:")
        for line in lines:
            print(line)
    if also is not None:
        print(f"wrote {also} (OpenCV FileStorage YAML)")
    if cal.views_rejected:
        print(f"dropped {len(cal.views_rejected)} pair(s):")
        for r in cal.views_rejected:
            print(f"  {r}")
    return 0
