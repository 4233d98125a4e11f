"""``bctscan calibrate``: chessboard stereo calibration from two sets of image files."""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys
from pathlib import Path

from bctscan.calib import DEFAULT_ALPHA, DEFAULT_MAX_RMS_PX, DEFAULT_MIN_VIEWS, MODELS, calibrate_stereo
from bctscan.errors import InputError
from bctscan.io import IMAGE_SUFFIXES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="stereo calibration from chessboard image pairs",
        description="Chessboard stereo calibration: finds the board's corners to sub-pixel "
        "precision, calibrates both cameras and their relative pose, computes the "
        "rectification, and writes it all (with the stereo RMS and per-view errors) as JSON. "
        "Pairs where the board is not found are dropped and named. A calibration that is "
        "clearly bad (too few pairs, RMS too high) is refused and nothing is written.",
    )
    p.add_argument("--left", required=True, metavar="GLOB",
                   help="left images, a quoted glob (e.g. 'calib/left_*.jpg'); JPEG/PNG/TIFF")
    p.add_argument("--right", required=True, metavar="GLOB", help="right images, a quoted glob")
    p.add_argument("--board", required=True, metavar="COLSxROWS",
                   help="INNER corners per row x per column, as OpenCV's pattern size (9x6 for a board of 10x7 squares)")
    p.add_argument("--square", required=True, type=float, metavar="MM", help="square side, mm")
    p.add_argument("-o", "--output", required=True, help="calibration JSON to write")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    p.add_argument("--max-rms", type=float, default=DEFAULT_MAX_RMS_PX, metavar="PX",
                   help=f"refuse a stereo RMS above this (default {DEFAULT_MAX_RMS_PX:g} px)")
    p.add_argument("--min-views", type=int, default=DEFAULT_MIN_VIEWS, metavar="N",
                   help=f"refuse with fewer usable pairs (default {DEFAULT_MIN_VIEWS})")
    p.add_argument("--model", choices=MODELS, default="standard",
                   help="lens model: standard (5-term Brown-Conrady per camera) or opencv-sample "
                   "(the model of OpenCV's stereo_calib sample)")
    p.add_argument("--alpha", type=float, default=DEFAULT_ALPHA,
                   help=f"rectification alpha, 0 = only valid pixels .. 1 = all source pixels (default {DEFAULT_ALPHA:g})")
    p.set_defaults(func=run)


def parse_board(text: str) -> tuple[int, int]:
    """``"9x6"`` -> (9, 6); raises InputError with the expected form otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text or "")
    if not m:
        raise InputError(f"--board {text!r} is not COLSxROWS; give the INNER corner counts, e.g. 9x6")
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 2 or rows < 2:
        raise InputError(f"--board {text}: each count must be at least 2 inner corners")
    return cols, rows


def expand(pattern: str, which: str) -> list[str]:
    """Expand a (quoted) glob to the image files it matches."""
    pattern = os.path.expanduser(pattern)
    paths = [p for p in glob.glob(pattern) if os.path.isfile(p)]
    if not paths:
        raise InputError(f"--{which} {pattern!r} matches no files")
    images = [p for p in paths if Path(p).suffix.lower() in IMAGE_SUFFIXES]
    if not images:
        raise InputError(f"--{which} {pattern!r} matches no JPEG, PNG or TIFF files")
    return images


def run(args: argparse.Namespace) -> int:
    cols, rows = parse_board(args.board)
    if not args.square > 0:
        raise InputError(f"--square {args.square:g}: the square side must be a positive length in mm")
    left = expand(args.left, "left")
    right = expand(args.right, "right")
    out = Path(args.output)
    if out.suffix.lower() != ".json":
        raise InputError(f"-o {out}: the calibration is written as JSON; name it *.json")
    progress = None
    if not args.json and sys.stderr.isatty():
        def progress(stage: str, fraction: float) -> None:
            print(f"\r{stage}: {fraction:4.0%}", end="" if fraction < 1 else "\n", file=sys.stderr, flush=True)
    cal = calibrate_stereo(
        left, right, cols, rows, args.square, progress, model=args.model,
        max_rms_px=args.max_rms, min_views=args.min_views, alpha=args.alpha,
    )
    cal.save(out)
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
        }
        print(json.dumps(doc))
        return 0
    w, h = cal.image_size
    print(f"wrote {out}: stereo RMS {cal.rms_px:.3f} px from {len(cal.views_used)} pairs "
          f"({w}x{h}), baseline {cal.baseline_mm:.1f} mm, "
          f"rectified row error {cal.quality['rectified_row_error_px']['mean']:.3f} px mean")
    if cal.views_rejected:
        print(f"dropped {len(cal.views_rejected)} pair(s):")
        for r in cal.views_rejected:
            print(f"  {r}")
    return 0
