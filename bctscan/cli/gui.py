"""``bctscan gui``: start the clinic desktop app (PySide6, imported only here, lazily)."""

from __future__ import annotations

import argparse
import importlib
import importlib.util

from bctscan.errors import BctscanError, MissingExtraError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan gui`` sub-command to the command line.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser("gui", help="start the clinic desktop app")
    p.add_argument("--scene", help="virtual rig scene when no cameras are connected")
    p.add_argument("--profile", help="rig profile file (JSON/YAML) to use")
    p.add_argument(
        "--startup-check", action="store_true", help="start, print the start-up time, and quit"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # the app imports Qt only once it starts: look for the [gui] extra's packages first
    """Run ``bctscan gui`` with its parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0: done; the others are :data:`bctscan.errors.EXIT_CODES`).
    """
    missing = [
        m for m in ("PySide6", "pyvista", "pyvistaqt") if importlib.util.find_spec(m) is None
    ]
    if missing:
        raise MissingExtraError("gui", f"the desktop app (missing: {', '.join(missing)})")
    try:
        app = importlib.import_module(
            "bctscan_ui.app"
        )  # never at module level: bctscan stays Qt-free
    except ImportError as exc:
        raise BctscanError(
            f"the desktop app is not installed ({exc}); install it with: pip install 'bctscan[gui]'"
        ) from None
    argv = []
    if args.scene:
        argv += ["--scene", args.scene]
    if args.profile:
        argv += ["--profile", args.profile]
    if args.startup_check:
        argv.append("--startup-check")
    return int(app.main(argv) or 0)
