"""``bctscan store add-operator``, ``unlock``, ``set-password``, ``disable-``/``enable-operator``.

Operator accounts: created, unlocked after failed logins, given a new password, disabled.
"""

from __future__ import annotations

import argparse

from bctscan.cli.store._helpers import (
    _password,
    _say,
    _session,
)


def cmd_add_operator(args: argparse.Namespace) -> int:
    """Run ``bctscan store add-operator``: create a login (admin).

    The password comes from ``$BCTSCAN_NEW_PASSWORD`` or a prompt (asked twice).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _session(args) as study:
        pw = _password("BCTSCAN_NEW_PASSWORD", f"new password for {args.username}: ", confirm=True)
        o = study.add_operator(args.username, pw, args.role, full_name=args.full_name)
        _say(args, f"added operator {o.username} ({o.role})", operator=o)
    return 0


def cmd_unlock(args: argparse.Namespace) -> int:
    """Run ``bctscan store unlock``: clear a user name's failed logins (admin).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _session(args) as study:
        study.unlock_operator(args.username)
        _say(args, f"unlocked {args.username}: failed logins cleared", unlocked=args.username)
    return 0


def cmd_set_password(args: argparse.Namespace) -> int:
    """Run ``bctscan store set-password``: set an operator's password.

    The new password comes from ``$BCTSCAN_NEW_PASSWORD`` or a prompt (asked twice).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _session(args) as study:
        pw = _password("BCTSCAN_NEW_PASSWORD", f"new password for {args.username}: ", confirm=True)
        study.set_password(args.username, pw)
        _say(args, f"password of {args.username} changed", password_changed=args.username)
    return 0


def cmd_disable_operator(args: argparse.Namespace) -> int:
    """Run ``bctscan store disable-operator``: stop an operator from logging in (admin).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _session(args) as study:
        study.disable_operator(args.username)
        _say(
            args,
            f"disabled {args.username}: they can no longer log in (their history stays)",
            disabled=args.username,
        )
    return 0


def cmd_enable_operator(args: argparse.Namespace) -> int:
    """Run ``bctscan store enable-operator``: let a disabled operator log in again.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _session(args) as study:
        study.enable_operator(args.username)
        _say(args, f"enabled {args.username}", enabled=args.username)
    return 0
