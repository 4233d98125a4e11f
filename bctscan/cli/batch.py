"""``bctscan batch``: reprocess every capture folder under a directory."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan batch`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser("batch", help="reprocess all capture folders under a directory")
    p.add_argument("input", help="folder searched recursively for capture folders")
    p.add_argument("--calibration", required=True, help="stereo calibration JSON")
    p.add_argument(
        "-o", "--out", required=True, help="results folder (one sub-folder per capture and key)"
    )
    p.add_argument("--params", help="reconstruction parameters (JSON/YAML)")
    p.add_argument("-j", "--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        nargs="?",
        const="local",
        help="run on Dask: a scheduler address, or no value for a local cluster",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object per capture")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``bctscan batch`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    from bctscan.batch import find_jobs, run_dask, run_local
    from bctscan.calib import StereoCalibration
    from bctscan.recon import ReconstructionParams

    StereoCalibration.load(args.calibration)  # fail fast, before starting workers
    if args.params:
        ReconstructionParams.load(args.params)
    jobs = find_jobs(args.input, args.calibration, args.params)

    def show(res):
        if args.json:
            print(json.dumps(res.__dict__), flush=True)
        elif res.ok:
            what = "reused" if res.skipped else f"{res.points:,} points in {res.seconds:.1f} s"
            print(f"ok    {res.name}: {what} -> {res.output}", flush=True)
            if res.note:
                print(f"      {res.note}", flush=True)
        else:
            print(f"FAIL  {res.name}: {res.message}", flush=True)

    if args.dask:
        results = run_dask(
            jobs,
            args.out,
            None if args.dask == "local" else args.dask,
            workers=max(1, args.workers),
            on_result=show,
        )
    else:
        results = run_local(jobs, args.out, workers=args.workers, on_result=show)
    failed = [r for r in results if not r.ok]
    if not args.json:
        print(
            f"{len(results) - len(failed)} of {len(results)} captures reconstructed",
            file=sys.stderr,
        )
    return 1 if failed else 0
