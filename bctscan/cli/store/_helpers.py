"""What every ``bctscan store`` action shares: opening the study, logging in, printing."""

from __future__ import annotations

import argparse
import getpass
import json
import os
import sys
from typing import TYPE_CHECKING, Any

from bctscan.errors import StoreError

if TYPE_CHECKING:
    from bctscan.store import Patient, Study


def _open(args: argparse.Namespace, *, create: bool = False) -> Study:
    from bctscan.store import Study

    return Study.open(args.store, archive=args.archive, create=create)


def _password(env: str, prompt: str, *, confirm: bool = False) -> str:
    pw = os.environ.get(env)
    if pw:
        return pw
    if not sys.stdin.isatty():
        raise StoreError(f"no password: set ${env} or run in a terminal to be asked")
    pw = getpass.getpass(prompt)
    if confirm and getpass.getpass("again: ") != pw:
        raise StoreError("the two passwords differ; nothing was changed")
    return pw


def _login(study: Study, args: argparse.Namespace) -> None:
    if not args.user:
        raise StoreError("log in with --user NAME (or set $BCTSCAN_USER)")
    study.login(args.user, _password("BCTSCAN_PASSWORD", f"password for {args.user}: "))


def _session(args: argparse.Namespace) -> Study:
    study = _open(args)
    try:
        _login(study, args)
    except BaseException:
        study.close()
        raise
    return study


def _patient(study: Study, ref: str) -> Patient:
    p = study.find_patient(ref)
    if p is None:
        try:
            p = study.patient(ref)
        except StoreError:
            raise StoreError(
                f"no patient with study ID or id {ref!r}; see 'bctscan store list'"
            ) from None
    return p


def _record(rec: Any, drop: tuple[str, ...] = ()) -> dict:
    """A store record as a JSON-ready dict (dates as ISO text, paths as strings)."""
    import dataclasses

    is_record = dataclasses.is_dataclass(rec) and not isinstance(rec, type)
    d = dataclasses.asdict(rec) if is_record else dict(rec)
    return {k: v for k, v in d.items() if k not in drop}


def _say(args: argparse.Namespace, text: str, **fields: Any) -> None:
    """Print ``text``, or with ``--json`` the ``fields`` as one JSON document (records as dicts)."""
    if getattr(args, "json", False):
        print(
            json.dumps(
                {k: _record(v) if _is_record(v) else v for k, v in fields.items()},
                indent=1,
                default=str,
            )
        )
    else:
        print(text)


def _is_record(value: object) -> bool:
    import dataclasses

    return dataclasses.is_dataclass(value) and not isinstance(value, type)
