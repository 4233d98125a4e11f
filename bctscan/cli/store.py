"""``bctscan store``: the study database and archive from the command line.

Every sub-command takes ``--store`` (a folder or database URL; default ``$BCTSCAN_STORE`` or
the user data folder) and, where it needs a login, ``--user`` (or ``$BCTSCAN_USER``); the
password comes from ``$BCTSCAN_PASSWORD`` or is asked for on the terminal.
"""

from __future__ import annotations

import argparse
import getpass
import json
import os
import sys

from bctscan.errors import StoreError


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


# -- helpers -----------------------------------------------------------------------------
def _open(args, *, create: bool = False):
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


def _login(study, args) -> None:
    if not args.user:
        raise StoreError("log in with --user NAME (or set $BCTSCAN_USER)")
    study.login(args.user, _password("BCTSCAN_PASSWORD", f"password for {args.user}: "))


def _session(args):
    study = _open(args)
    try:
        _login(study, args)
    except BaseException:
        study.close()
        raise
    return study


def _patient(study, ref: str):
    p = study.find_patient(ref)
    if p is None:
        try:
            p = study.patient(ref)
        except StoreError:
            raise StoreError(
                f"no patient with study ID or id {ref!r}; see 'bctscan store list'"
            ) from None
    return p


# -- commands ----------------------------------------------------------------------------
def cmd_init(args) -> int:
    """Run ``bctscan store init``: create a study and its first admin.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).

    Raises
    ------
    bctscan.errors.StoreError
        A study already exists there (nothing is asked or changed), or no password
        is given (no ``$BCTSCAN_PASSWORD`` and no terminal).
    """
    from bctscan.errors import StudyNotFoundError
    from bctscan.store import Study
    from bctscan.store._identity import key_path

    try:  # refuse an existing study before asking for anything
        existing = Study.open(args.store, archive=args.archive)
    except StudyNotFoundError:
        existing = None
    if existing is not None:
        existing.close()  # its location, never a password
        raise StoreError(
            f"a study already exists at {existing.location}; nothing was changed (use it "
            f"with --store, or choose an empty folder)"
        )
    pw = _password("BCTSCAN_PASSWORD", f"new password for admin {args.admin}: ", confirm=True)
    with Study.create(args.store, archive=args.archive) as study:
        study.add_operator(args.admin, pw, "admin")
        _say(
            args,
            f"created study {study.location}\n  archive {study.archive.root}\n"
            f"  admin {args.admin}\n"
            f"  identity key {key_path()} (keep it safe and apart from the study: without it "
            f"names cannot be read)",
            study=str(study.location),
            archive=str(study.archive.root),
            admin=args.admin,
            identity_key=str(key_path()),
        )
    return 0


def cmd_verify(args) -> int:
    """Run ``bctscan store verify``: check every file of the study against its checksum.

    With ``--read-only`` the study is opened without writing anything.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        0 when everything is intact, 1 when the report lists a problem.
    """
    from bctscan.store import Study

    opener = (
        (lambda: Study.open_read_only(args.store, archive=args.archive))
        if args.read_only
        else (lambda: _open(args))
    )
    with opener() as study:
        rep = study.verify(read_only=args.read_only)
        if args.json:
            print(
                json.dumps(
                    {
                        "ok": rep.ok,
                        "problems": rep.problems,
                        "debris": rep.debris,
                        "files_checked": rep.files_checked,
                        "captures": rep.captures,
                        "reconstructions": rep.reconstructions,
                        "calibrations": rep.calibrations,
                        "audit_rows": rep.audit_rows,
                        "audit_head": rep.audit_head,
                    },
                    indent=2,
                )
            )
        else:
            print(rep.format())
    return 0 if rep.ok else 1


def cmd_backup(args) -> int:
    """Run ``bctscan store backup``: copy a SQLite study into a new folder, every file checked.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    with _open(args) as study:
        b = study.backup(args.output)
    _say(
        args,
        f"backed up {study.location} to {b.path}: {b.captures} captures, {b.reconstructions} "
        f"reconstructions, {b.calibrations} calibrations, {b.files} files ({b.bytes / 1e6:.1f} MB) "
        f"checked; check it with 'bctscan store verify --store {b.path}'",
        study=str(study.location),
        backup=b,
    )
    return 0


def cmd_purge(args) -> int:
    """Run ``bctscan store purge``: delete a patient for good (consent withdrawn).

    What remains is a tombstone: a random id, when and by whom.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).

    Raises
    ------
    bctscan.errors.StoreError
        ``--yes`` is not given (nothing is deleted), or the purge is refused.
    """
    if not args.yes:
        raise StoreError(
            f"purging {args.study_id} deletes the patient, their visits, captures and results for "
            f"good; add --yes to confirm"
        )
    with _session(args) as study:
        t = study.purge_patient(_patient(study, args.study_id), reason=args.reason)
        text = (
            f"purged {args.study_id}: {t.visits} visits, {t.captures} captures, "
            f"{t.reconstructions} reconstructions, {t.folders} archive folders deleted; "
            f"tombstone {t.id}"
        )
        if not t.compacted:
            text += (
                "\nnote: another program has the study open; its write-ahead log still holds the "
                "deleted data and is emptied when the last program closes the study"
            )
        _say(args, text, study_id=args.study_id, purged=t)
    return 0


def _record(rec, drop: tuple[str, ...] = ()) -> dict:
    """A store record as a JSON-ready dict (dates as ISO text, paths as strings)."""
    import dataclasses

    is_record = dataclasses.is_dataclass(rec) and not isinstance(rec, type)
    d = dataclasses.asdict(rec) if is_record else dict(rec)
    return {k: v for k, v in d.items() if k not in drop}


def _say(args, text: str, **fields) -> None:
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


def _is_record(value) -> bool:
    import dataclasses

    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def _list_json(study, args) -> dict:
    """``store list --json``: the same content as the text listing, as one document."""
    if args.what == "operators":
        return {"operators": [_record(o) for o in study.operators()]}
    if args.what == "trash":
        return {
            "trash": [{"type": type(i).__name__.lower(), **_record(i)} for i in study.trashed()]
        }
    if args.what == "audit":
        return {"audit": [_record(e) for e in study.audit(limit=args.limit)]}
    if args.what == "calibrations":
        return {"calibrations": [_record(c) for c in study.calibrations()]}
    patients = [_patient(study, args.patient)] if args.patient else study.patients()
    out = []
    for p in patients:
        item = _record(p)
        if args.identified:
            item["identity"] = _record(study.identity(p))
        if args.what != "patients":
            item["visits"] = []
            for v in study.visits(p):
                visit = _record(v)
                visit["captures"] = []
                for c in study.captures(v):
                    cap = _record(c, drop=() if args.paths else ("path",))
                    cap["reconstructions"] = [
                        _record(r, drop=() if args.paths else ("mesh_path",))
                        for r in study.reconstructions(c)
                    ]
                    visit["captures"].append(cap)
                item["visits"].append(visit)
        out.append(item)
    return {"patients": out}


def cmd_list(args) -> int:
    """Run ``bctscan store list``: patients, visits, captures, results, or other lists.

    ``what`` picks operators, the trash, the audit log, calibrations, patients only, or
    patients with their visits, captures and reconstructions; ``--json`` prints one
    document with the same content.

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
        if args.json:
            print(json.dumps(_list_json(study, args), indent=1, default=str))
            return 0
        if args.what == "operators":
            for o in study.operators():
                state = (
                    "locked (bctscan store unlock)"
                    if o.locked
                    else ("active" if o.active else "disabled")
                )
                failed = (
                    f"  {o.failed_logins} failed logins" if o.failed_logins and not o.locked else ""
                )
                print(f"{o.username:20s} {o.role:10s} {state}{failed}")
            return 0
        if args.what == "trash":
            for item in study.trashed():
                label = getattr(item, "study_id", None) or getattr(item, "kind", "") or ""
                print(
                    f"{type(item).__name__.lower():15s} {item.id}  {label}  "
                    f"trashed {item.trashed_at:%Y-%m-%d %H:%M}"
                )
            return 0
        if args.what == "audit":
            for e in study.audit(limit=args.limit):
                origin = f"  (imported history of study {e.origin_study})" if e.origin_study else ""
                print(
                    f"{e.at:%Y-%m-%d %H:%M:%S} {e.username or '-':15s} {e.action:13s} "
                    f"{e.entity_type:14s} "
                    f"{e.entity_id or ''}{origin}"
                )
            return 0
        if args.what == "calibrations":
            for c in study.calibrations():
                print(f"{c.id}  rms {c.rms_px:.3f} px  {c.label or ''}")
            return 0
        patients = [_patient(study, args.patient)] if args.patient else study.patients()
        for p in patients:
            extra = ""
            if args.identified:
                ident = study.identity(p)
                extra = "  " + ", ".join(
                    str(v) for v in (ident.name, ident.birth_date, ident.hospital_number) if v
                )
            print(f"{p.study_id}  ({p.id}){extra}")
            if args.what == "patients":
                continue
            for v in study.visits(p):
                print(f"  visit {v.date} {v.kind:9s} {v.id}")
                for c in study.captures(v):
                    qa = ",".join(f"{k}={val}" for k, val in sorted(c.qa.items()))
                    print(
                        f"    capture {c.id}  {c.created_at:%Y-%m-%d %H:%M}  by {c.operator}  {qa}"
                        + (f"\n      {c.path}" if args.paths else "")
                    )
                    for r in study.reconstructions(c):
                        print(
                            f"      reconstruction {r.id}  code {r.code_version}  key {r.key[:12]}"
                            + (f"\n        {r.mesh_path}" if args.paths else "")
                        )
    return 0


def cmd_export(args) -> int:
    """Run ``bctscan store export``: write a zip of some or all patients.

    De-identified unless ``--identified`` (admin).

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
        pats = [_patient(study, ref) for ref in args.patient] if args.patient else None
        s = study.export(
            args.output,
            patients=pats,
            identified=args.identified,
            include_trashed=args.include_trashed,
            include_notes=args.include_notes,
        )
        _say(
            args,
            f"wrote {s.path}: {s.patients} patients, {s.visits} visits, {s.captures} captures, "
            f"{s.reconstructions} reconstructions, {s.files} files, "
            f"{'IDENTIFIED' if s.identified else 'de-identified'}",
            export=s,
        )
    return 0


def cmd_import(args) -> int:
    """Run ``bctscan store import``: import an export zip, keeping its IDs, and verify it.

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
        s = study.import_zip(args.zip)
        _say(
            args,
            f"imported {args.zip}: {s.patients} patients, {s.visits} visits, "
            f"{s.captures} captures, {s.reconstructions} reconstructions, "
            f"{s.calibrations} calibrations; {s.skipped} already present; "
            f"{s.files_verified} files verified",
            zip=args.zip,
            imported=s,
        )
    return 0


def cmd_add_operator(args) -> int:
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


def cmd_unlock(args) -> int:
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


def cmd_set_password(args) -> int:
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


def cmd_disable_operator(args) -> int:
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


def cmd_enable_operator(args) -> int:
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


def cmd_add_patient(args) -> int:
    """Run ``bctscan store add-patient``: create a patient by study ID; prints its id.

    An existing study ID gives the existing patient.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).

    Raises
    ------
    bctscan.errors.InputError
        The study ID breaks the rule (:func:`bctscan.store.check_study_id`), in the words
        the Study API uses; refused before any password is asked for.
    """
    from bctscan.store import check_study_id

    check_study_id(args.study_id)  # refused before the password is asked for
    with _session(args) as study:
        p = study.find_or_create_patient(args.study_id)
        _say(args, p.id, patient=p)
    return 0


def cmd_add_visit(args) -> int:
    """Run ``bctscan store add-visit``: create a visit for a patient; prints its id.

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
        v = study.add_visit(_patient(study, args.study_id), args.kind, args.date, notes=args.notes)
        _say(args, v.id, visit=v)
    return 0


def cmd_ingest(args) -> int:
    """Run ``bctscan store ingest``: copy a capture folder into the archive for a visit.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (prints the capture id; a failure raises).

    Raises
    ------
    bctscan.errors.StoreError
        ``--qa`` is not a JSON object, or the capture is refused (see
        :meth:`bctscan.store.Study.add_capture`).
    """
    qa = {}
    if args.qa:
        try:
            qa = json.loads(args.qa)
        except ValueError:
            raise StoreError(f"--qa {args.qa!r} is not a JSON object") from None
        if not isinstance(qa, dict):
            raise StoreError(f"--qa {args.qa!r} is not a JSON object")
    with _session(args) as study:
        c = study.add_capture(args.visit, folder=args.folder, qa=qa)
        _say(args, c.id, capture=c)
    return 0


def _trash_or_restore(args, restore: bool) -> int:
    with _session(args) as study:
        ident = _patient(study, args.id).id if args.kind == "patient" else args.id
        (study.restore if restore else study.trash)(ident, kind=args.kind)
        _say(
            args,
            f"{'restored' if restore else 'moved to the trash'}: {args.kind} {args.id}",
            **{"restored" if restore else "trashed": {"kind": args.kind, "id": ident}},
        )
    return 0


def cmd_trash(args) -> int:
    """Run ``bctscan store trash``: move an item to the trash (reversible).

    The item is a patient, visit, capture, reconstruction or calibration;
    ``bctscan store restore`` brings it back.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    return _trash_or_restore(args, False)


def cmd_restore(args) -> int:
    """Run ``bctscan store restore``: take an item out of the trash.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0 (a failure raises, with its own exit code).
    """
    return _trash_or_restore(args, True)
