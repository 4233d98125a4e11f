"""``bctscan store list``: patients, visits, captures, results, operators, trash, audit."""

from __future__ import annotations

import argparse
import json

from bctscan.cli.store._helpers import (
    _patient,
    _record,
    _session,
)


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


def cmd_list(args: argparse.Namespace) -> int:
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
            for cal in study.calibrations():
                rms = "rms not recorded" if cal.rms_px is None else f"rms {cal.rms_px:.3f} px"
                print(f"{cal.id}  {rms}  {cal.label or ''}")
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
