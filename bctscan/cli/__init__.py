"""The ``bctscan`` command line: thin wrappers that parse, call the library and print.

Each sub-command lives in its own module of this package exposing
``register(subparsers) -> None``; that function adds a parser whose ``func`` default takes the
parsed ``argparse.Namespace`` and returns an exit code. Library errors
(:class:`bctscan.errors.BctscanError`) become one line on stderr and a non-zero exit code.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys

from bctscan import __version__
from bctscan.errors import BctscanError

#: Order in ``bctscan --help``; modules not listed come after, alphabetically.
_ORDER = ["demo", "sim", "pattern", "calibrate", "calib", "reconstruct", "assess", "store", "batch", "gui"]


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every sub-command, or with just ``only`` (its module alone is imported,
    so that e.g. ``bctscan gui`` does not pay for the other commands' imports)."""
    parser = argparse.ArgumentParser(
        prog="bctscan",
        description="Stereo structured-light torso scanner for cosmetic follow-up after BCT.",
    )
    parser.add_argument("--version", action="version", version=f"bctscan {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    names = [m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")]
    names.sort(key=lambda n: (_ORDER.index(n) if n in _ORDER else len(_ORDER), n))
    if only is not None and only in names:
        names = [only]
    for name in names:
        module = importlib.import_module(f"{__name__}.{name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def _command_in(argv: list[str]) -> str | None:
    """The sub-command named in ``argv`` (first word not starting with '-'), if any."""
    for a in argv:
        if not a.startswith("-"):
            return a
        if a in ("-h", "--help", "--version"):
            return None
    return None


def main(argv: list[str] | None = None) -> int:
    args_in = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=_command_in(args_in))
    args = parser.parse_args(args_in)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except BctscanError as exc:
        print(f"bctscan {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"bctscan {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
