"""``bctscan demo``: the main job on the built-in virtual rig, no hardware needed."""

from __future__ import annotations

import argparse
import json
import sys
import time


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan demo`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "demo",
        help="capture a mannequin on the virtual rig, reconstruct it and print the accuracy",
        description="Capture a mannequin on the built-in virtual rig (two DSLRs and a stripe "
        "projector), calibrate from rendered chessboards, reconstruct the torso surface and "
        "measure it against the exact ground truth.",
    )
    p.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    p.add_argument("--scene", default="default", help="virtual scene: default, hard, ptotic")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scale", type=float, default=1.0, help="image scale (1.0 = 3008x2000)")
    p.add_argument("--json", action="store_true", help="print one JSON summary instead of text")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan demo`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.validate import run_validation

    last: dict[str, str | None] = {"step": None}
    t0 = time.perf_counter()

    def progress(step: str, frac: float) -> None:
        top = step.split(":", maxsplit=1)[0]
        if not args.json and top != last["step"] and frac == 0.0:
            last["step"] = top
            print(f"[{time.perf_counter() - t0:6.1f} s] {top} ...", file=sys.stderr, flush=True)

    result = run_validation(
        args.out, scene=args.scene, seed=args.seed, scale=args.scale, progress=progress
    )
    if args.json:
        print(json.dumps(result.summary()))
        return 0
    from bctscan.calib import StereoCalibration

    rec = result.reconstruction
    accuracy = result.accuracy

    w, h = StereoCalibration.load(result.calibration_path).image_size
    size = f", {w}x{h} px"
    print(f"\nbctscan demo — scene '{args.scene}', seed {args.seed}{size}")
    steps = ", ".join(f"{k} {v:.1f} s" for k, v in result.seconds.items())
    print(f"steps: {steps}")
    print(
        f"reconstruction: {len(rec.vertices):,} points, {len(rec.faces):,} triangles in "
        f"{rec.timings.get('total', 0.0):.2f} s"
    )
    print("\naccuracy against ground truth (calibration estimated from rendered chessboards):")
    print(accuracy.format())
    print("\nwrote:")
    print(f"  capture      {result.capture_dir}")
    print(f"  calibration  {result.calibration_path}")
    print(f"  mesh (PLY)   {result.mesh_path}")
    for p in result.plots:
        print(f"  plot         {p}")
    return 0
