"""``bctscan pattern``: write the projector slide."""

from __future__ import annotations

import argparse

from pydantic import ValidationError

from bctscan.errors import InputError
from bctscan.io import write_image
from bctscan.rig._pattern import landmark_columns, render_slide
from bctscan.rig._profile import RigProfile, StripePattern


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan pattern`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser("pattern", help="write the projector's stripe slide as an image")
    p.add_argument("-o", "--output", required=True, help="PNG/TIFF file to write")
    p.add_argument("--profile", help="rig profile (JSON/YAML) whose pattern to use")
    p.add_argument("--width", type=int, help="slide width, projector px")
    p.add_argument("--height", type=int, help="slide height, projector px")
    p.add_argument("--period", type=int, help="stripe period (black + white), px")
    p.add_argument("--landmark-width", type=float, help="landmark width, in periods")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan pattern`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    base = RigProfile.load(args.profile).pattern if args.profile else StripePattern()
    overrides = {
        k: v
        for k, v in {
            "width": args.width,
            "height": args.height,
            "period_px": args.period,
            "landmark_width_periods": args.landmark_width,
        }.items()
        if v is not None
    }
    try:
        pattern = StripePattern(**{**base.model_dump(), **overrides})
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"]) or "slide"
        raise InputError(f"invalid slide setting {field}: {err['msg']}") from None
    if not args.output.lower().endswith((".png", ".tif", ".tiff")):
        raise InputError(f"slide {args.output} must be PNG or TIFF (lossless), not JPEG")
    write_image(args.output, render_slide(pattern))
    lo, hi = landmark_columns(pattern)
    print(
        f"wrote {args.output}: {pattern.width}x{pattern.height}, period {pattern.period_px} px, "
        f"landmark columns {lo}-{hi - 1}"
    )
    return 0
