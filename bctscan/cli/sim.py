"""``bctscan sim``: render a virtual capture (images, calibration views, ground truth)."""

from __future__ import annotations

import argparse
import time

from bctscan.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan sim`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    from bctscan.sim._scenes import SCENES

    p = sub.add_parser(
        "sim", help="render a virtual capture folder with ground truth (no hardware)"
    )
    p.add_argument(
        "-o", "--output", required=True, help="capture folder to create (must not exist)"
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--scene", default="default", help=f"named scene: {', '.join(SCENES)} (default: default)"
    )
    g.add_argument("--config", help="scene config file (JSON or YAML), see bctscan.sim.SceneConfig")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed -> same images)")
    p.add_argument(
        "--scale", type=float, default=1.0, help="image size factor, e.g. 0.5 -> 1504x1000"
    )
    p.add_argument("--no-calibration", action="store_true", help="skip the chessboard views")
    p.add_argument(
        "--write-config", metavar="FILE", help="only write the chosen scene's config to FILE"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan sim`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.sim import load_scene, named_scene, simulate

    cfg = load_scene(args.config) if args.config else named_scene(args.scene)
    if args.write_config:
        cfg.save(args.write_config)
        print(f"wrote scene config {args.write_config} ({cfg.name})")
        return 0
    if not (0.05 <= args.scale <= 4.0):
        raise InputError(f"--scale {args.scale} is out of range; use 0.05 to 4")
    t0 = time.perf_counter()
    folder = simulate(
        cfg, args.output, seed=args.seed, scale=args.scale, calibration=not args.no_calibration
    )
    dt = time.perf_counter() - t0
    meta = folder.meta.get("meta", {})
    prof = folder.profile()
    n_calib = sum(1 for k in folder.meta.get("extra_files", {}) if k.startswith("calib/left_"))
    print(f"wrote virtual capture {folder.path} (scene {cfg.name}, seed {args.seed}) in {dt:.1f} s")
    names = " ".join(
        folder.frames[r]["file"] for r in ("left", "right", "side") if r in folder.frames
    )
    print(f"  {names}: {prof.left.width}x{prof.left.height} px")
    if n_calib:
        print(f"  calib/: {n_calib} chessboard pairs + board.json")
    print("  truth/truth.npz, truth/mesh.ply: ground truth in the left camera frame, mm")
    timings = meta.get("render_s", {})
    if timings:
        print("  timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()))
    return 0
