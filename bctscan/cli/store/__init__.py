"""``bctscan store``: the study database and archive from the command line.

Every sub-command takes ``--store`` (a folder or database URL; default ``$BCTSCAN_STORE`` or
the user data folder) and, where it needs a login, ``--user`` (or ``$BCTSCAN_USER``); the
password comes from ``$BCTSCAN_PASSWORD`` or is asked for on the terminal.

The parser is here; the actions are grouped by what they work on: the study as a whole
(``_maintain``), listings (``_listing``), export and import (``_exchange``), operators
(``_operators``) and records (``_records``), with what they share in ``_helpers``.
"""

from __future__ import annotations

import argparse
import os

from bctscan.cli.store._exchange import cmd_export, cmd_import
from bctscan.cli.store._helpers import _session  # noqa: F401 - 'bctscan report' logs in with it
from bctscan.cli.store._listing import cmd_list
from bctscan.cli.store._maintain import cmd_backup, cmd_init, cmd_purge, cmd_verify
from bctscan.cli.store._operators import (
    cmd_add_operator,
    cmd_disable_operator,
    cmd_enable_operator,
    cmd_set_password,
    cmd_unlock,
)
from bctscan.cli.store._records import (
    cmd_add_patient,
    cmd_add_visit,
    cmd_ingest,
    cmd_restore,
    cmd_trash,
)


def _common(p: argparse.ArgumentParser, *, login: bool = True) -> None:
    p.add_argument(
        "--store",
        help="study folder or database URL (default: $BCTSCAN_STORE or the user data folder)",
    )
    p.add_argument(
        "--archive",
        help="archive folder (PostgreSQL studies; default: the one recorded in the study)",
    )
    if login:
        p.add_argument(
            "--user",
            default=os.environ.get("BCTSCAN_USER"),
            help="operator to log in as (default: $BCTSCAN_USER); "
            "password from $BCTSCAN_PASSWORD or a prompt",
        )


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``bctscan store`` sub-commands to the command line.

    init, verify, backup, purge, list, export, import, add-operator, add-patient,
    add-visit, ingest, unlock, set-password, disable-operator, enable-operator, trash and
    restore; every one accepts ``--json``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``bctscan`` parser's sub-commands.
    """
    p = sub.add_parser(
        "store", help="the study store: init, verify, list, export, import, operators"
    )
    ss = p.add_subparsers(dest="store_command", metavar="ACTION", required=True)

    q = ss.add_parser("init", help="create a study and its first admin")
    _common(q, login=False)
    q.add_argument("--admin", default="admin", help="user name of the first admin (default: admin)")
    q.set_defaults(func=cmd_init)

    q = ss.add_parser(
        "verify",
        help="check every file of the study against its checksum; exit 1 if anything is wrong",
    )
    _common(q, login=False)
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.add_argument(
        "--read-only",
        action="store_true",
        help="write nothing (no migration, recovery, audit row or lock file): for read-only copies",
    )
    q.set_defaults(func=cmd_verify)

    q = ss.add_parser(
        "backup",
        help="consistent copy of a SQLite study (database + archive, every file checked) "
        "into a new folder, safe while others write",
    )
    _common(q, login=False)
    q.add_argument(
        "-o",
        "--output",
        required=True,
        help="new folder for the backup (must not exist or be empty)",
    )
    q.set_defaults(func=cmd_backup)

    q = ss.add_parser(
        "purge",
        help="consent withdrawn: delete a patient for good, leaving an anonymous tombstone (admin)",
    )
    _common(q)
    q.add_argument("--study-id", required=True, help="the patient's study ID")
    q.add_argument(
        "--reason",
        default="consent withdrawn",
        help="why (recorded in the audit log; must not identify the patient)",
    )
    q.add_argument("--yes", action="store_true", help="confirm: this cannot be undone")
    q.set_defaults(func=cmd_purge)

    q = ss.add_parser("list", help="list patients, visits, captures and reconstructions")
    _common(q)
    q.add_argument(
        "what",
        nargs="?",
        default="tree",
        choices=["tree", "patients", "operators", "trash", "audit", "calibrations"],
    )
    q.add_argument("--patient", help="only this study ID")
    q.add_argument(
        "--identified", action="store_true", help="show identifying fields (nurse/admin)"
    )
    q.add_argument("--limit", type=int, default=50, help="audit events to show (default 50)")
    q.add_argument(
        "--paths", action="store_true", help="show the archive folder of each capture and mesh"
    )
    q.add_argument("--json", action="store_true", help="print one JSON document instead of text")
    q.set_defaults(func=cmd_list)

    q = ss.add_parser(
        "export", help="write patients (default: all) to a zip, de-identified unless --identified"
    )
    _common(q)
    q.add_argument("-o", "--output", required=True, help="zip file to write")
    q.add_argument("--patient", action="append", help="study ID to export (repeat; default: all)")
    q.add_argument(
        "--identified", action="store_true", help="include identifying fields (admin only)"
    )
    q.add_argument(
        "--include-trashed", action="store_true", help="also export what is in the trash"
    )
    q.add_argument(
        "--include-notes",
        action="store_true",
        help="keep free-text visit notes in a de-identified export (check them first)",
    )
    q.set_defaults(func=cmd_export)

    q = ss.add_parser("import", help="import an export zip, keeping its IDs, and verify it (admin)")
    _common(q)
    q.add_argument("zip", help="export zip to import")
    q.set_defaults(func=cmd_import)

    q = ss.add_parser(
        "add-operator",
        help="create a login (admin); password from $BCTSCAN_NEW_PASSWORD or a prompt",
    )
    _common(q)
    q.add_argument("username")
    q.add_argument("--role", required=True, choices=["nurse", "researcher", "admin"])
    q.add_argument("--full-name")
    q.set_defaults(func=cmd_add_operator)

    q = ss.add_parser(
        "add-patient", help="create a patient by pseudonymous study ID (prints its id)"
    )
    _common(q)
    q.add_argument("study_id")
    q.set_defaults(func=cmd_add_patient)

    q = ss.add_parser("add-visit", help="create a visit for a patient (prints its id)")
    _common(q)
    q.add_argument("study_id")
    q.add_argument("--kind", required=True, choices=["pre-op", "post-op", "follow-up"])
    q.add_argument("--date", help="YYYY-MM-DD (default: today)")
    q.add_argument("--notes")
    q.set_defaults(func=cmd_add_visit)

    q = ss.add_parser(
        "ingest", help="copy a capture folder into the archive for a visit (prints the capture id)"
    )
    _common(q)
    q.add_argument("folder", help="capture folder (capture.json, left/right images, rig.json)")
    q.add_argument("--visit", required=True, help="visit id (see 'bctscan store list')")
    q.add_argument("--qa", help="QA flags as a JSON object")
    q.set_defaults(func=cmd_ingest)

    q = ss.add_parser("unlock", help="let a user locked after failed logins log in again (admin)")
    _common(q)
    q.add_argument("username")
    q.set_defaults(func=cmd_unlock)

    q = ss.add_parser(
        "set-password",
        help="set an operator's password (admin; or your own); new one from "
        "$BCTSCAN_NEW_PASSWORD or a prompt",
    )
    _common(q)
    q.add_argument("username")
    q.set_defaults(func=cmd_set_password)

    for name, verb in (
        ("disable-operator", "stop an operator from logging in (admin)"),
        ("enable-operator", "let a disabled operator log in again (admin)"),
    ):
        q = ss.add_parser(name, help=verb)
        _common(q)
        q.add_argument("username")
        q.set_defaults(
            func=cmd_disable_operator if name == "disable-operator" else cmd_enable_operator
        )

    for name, verb in (
        ("trash", "move to the trash (reversible)"),
        ("restore", "take out of the trash"),
    ):
        q = ss.add_parser(
            name, help=f"{verb}: a patient, visit, capture, reconstruction or calibration"
        )
        _common(q)
        q.add_argument(
            "kind", choices=["patient", "visit", "capture", "reconstruction", "calibration"]
        )
        q.add_argument("id", help="its id (for a patient, the study ID also works)")
        q.set_defaults(func=cmd_trash if name == "trash" else cmd_restore)

    for q in ss.choices.values():  # every action reports: one JSON document with --json
        if not any("--json" in a.option_strings for a in q._actions):
            q.add_argument(
                "--json", action="store_true", help="print the outcome as one JSON document"
            )
