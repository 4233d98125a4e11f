"""The ``bctscan`` command line: thin wrappers that parse, call the library and print.

Each sub-command lives in its own module of this package exposing
``register(subparsers) -> None``; that function adds a parser whose ``func`` default takes the
parsed ``argparse.Namespace`` and returns an exit code. Library errors
(:class:`bctscan.errors.BctscanError`) become one line on stderr and exit code 3; a usage error
is 2, a check that failed 1, a bug 70 (:data:`bctscan.errors.EXIT_CODES`).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
import traceback

from bctscan import __version__
from bctscan.errors import EXIT_CODES, BctscanError

#: Order in ``bctscan --help``; modules not listed come after, alphabetically.
_ORDER = [
    "demo",
    "sim",
    "pattern",
    "calibrate",
    "calib",
    "reconstruct",
    "assess",
    "store",
    "batch",
    "gui",
]


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Build the ``bctscan`` parser with every sub-command, or with just one.

    With ``only``, that sub-command's module alone is imported, so that e.g. ``bctscan gui``
    does not pay for the other commands' imports.

    Parameters
    ----------
    only : str, optional
        The sub-command to register alone; a name that is not a sub-command (or None)
        registers them all.

    Returns
    -------
    argparse.ArgumentParser
        The parser; ``-v``/``--verbose`` is accepted before and after every sub-command.
    """
    parser = argparse.ArgumentParser(
        prog="bctscan",
        description="Stereo structured-light torso scanner for cosmetic follow-up after BCT.",
        epilog="exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    parser.add_argument("--version", action="version", version=f"bctscan {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="log progress details to stderr"
    )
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
    for command in sub.choices.values():
        _accept_global_flags(command)
    return parser


def _accept_global_flags(parser: argparse.ArgumentParser) -> None:
    """``-v`` after the sub-command too (``bctscan store verify -v``), at every level."""
    if not any("--verbose" in a.option_strings for a in parser._actions):
        parser.add_argument(
            "-v",
            "--verbose",
            action="store_true",
            default=argparse.SUPPRESS,
            help="log progress details to stderr",
        )
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _accept_global_flags(child)


def _command_in(argv: list[str]) -> str | None:
    """The sub-command named in ``argv`` (first word not starting with '-'), if any."""
    for a in argv:
        if not a.startswith("-"):
            return a
        if a in ("-h", "--help", "--version"):
            return None
    return None


def main(argv: list[str] | None = None) -> int:
    """Run the ``bctscan`` command line and turn its outcome into an exit code.

    A `bctscan.errors.BctscanError` is printed as one ``error:`` line on stderr; any other
    exception is reported as an internal error (with its traceback under ``-v``).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        0 on success, the error's ``exit_code`` for a `bctscan.errors.BctscanError`, 2 when
        no sub-command is given (the help is printed), 130 when interrupted, 70 for an
        internal error.
    """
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
    except Exception as exc:  # noqa: BLE001  a bug: one line for the user, the traceback with -v
        if args.verbose:
            traceback.print_exc()
        print(
            f"bctscan {args.command}: internal error: {type(exc).__name__}: {exc} (this is a bug; "
            "please report it with the output of the same command run with -v)",
            file=sys.stderr,
        )
        return 70


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
