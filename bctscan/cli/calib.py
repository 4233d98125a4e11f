"""``bctscan calib export``: a calibration JSON as OpenCV FileStorage YAML."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bctscan.calib import StereoCalibration, write_opencv_yaml
from bctscan.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan calib`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "calib",
        help="work with a calibration file (export to OpenCV)",
        description="Work with a stereo calibration written by 'bctscan calibrate'.",
    )
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    e = actions.add_parser(
        "export",
        help="write a calibration as OpenCV FileStorage YAML",
        description="Write CALIB.json as OpenCV FileStorage YAML: K1 D1 K2 D2 R T, the "
        "rectification R1 R2 P1 P2 Q and the image size, readable with cv2.FileStorage(path, "
        "cv2.FILE_STORAGE_READ).",
    )
    e.add_argument(
        "calibration", metavar="CALIB.json", help="calibration written by 'bctscan calibrate'"
    )
    e.add_argument("-o", "--output", required=True, metavar="FILE.yml", help="YAML file to write")
    e.add_argument(
        "--json", action="store_true", help="print what was written as one JSON document"
    )
    e.set_defaults(func=run_export)
    p.set_defaults(func=_no_action, _parser=p)


def _no_action(args: argparse.Namespace) -> int:
    raise InputError(
        "say what to do with the calibration, e.g. 'bctscan calib export CALIB.json -o calib.yml'"
    )


def run_export(args: argparse.Namespace) -> int:
    """Run ``bctscan calib export`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    out = Path(args.output)
    if out.suffix.lower() not in (".yml", ".yaml"):
        raise InputError(f"-o {out}: the OpenCV file is YAML; name it *.yml")
    cal = StereoCalibration.load(args.calibration)
    write_opencv_yaml(cal, out)
    if args.json:
        print(
            json.dumps(
                {
                    "output": str(out),
                    "format": "opencv-filestorage-yaml",
                    "calibration_id": cal.id,
                    "image_size": list(cal.image_size),
                    "baseline_mm": round(cal.baseline_mm, 4),
                }
            )
        )
    else:
        print(
            f"wrote {out}: OpenCV FileStorage YAML of calibration {cal.id} "
            f"({cal.image_size[0]}x{cal.image_size[1]}, baseline {cal.baseline_mm:.1f} mm)"
        )
    return 0
