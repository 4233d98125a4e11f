"""The tamper-evident audit log: every row that happens here is a link of a hash chain.

Each row that happened in this study gets the next sequence number ``seq`` and::

    content_hash = SHA-256(canonical JSON of id, at, operator, action, entity, detail, origin)
    row_hash     = SHA-256("<seq>:<prev_hash>:<content_hash>")     prev_hash of seq 1: 64 zeros

``audit_head`` holds the newest ``(seq, row_hash)``; an append locks that row (``SELECT ...
FOR UPDATE`` on PostgreSQL; SQLite write transactions are serialised by ``BEGIN
IMMEDIATE``), so two writers never fork the chain. Editing a row changes its content hash,
deleting one leaves a gap or a broken link, deleting the newest disagrees with the head:
:func:`chain_problems` names the row. (Someone able to rewrite the whole database can also
rewrite the whole chain; record the head hash that ``verify`` prints somewhere else to
detect that too.)

Rows imported from another study are history, not events of this study: they carry
``origin_study`` and ``imported_at``, have no ``seq``, and the import event (a link of the
chain) records the SHA-256 of their content hashes, so they are tamper-evident as well.

A purge (consent withdrawal) redacts the rows about the patient: their content is blanked,
their ``content_hash`` kept, ``redacted_by`` names the tombstone, and the purge event lists
their ids; the chain still verifies.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from collections.abc import Iterable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

GENESIS = "0" * 64
FORMAT = "bctscan-audit-1"
HEAD_ID = 1


def _iso(t: _dt.datetime | None) -> str | None:
    """UTC ISO 8601 with microseconds (SQLite returns naive UTC, PostgreSQL aware)."""
    if t is None:
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.UTC)
    return t.astimezone(_dt.UTC).isoformat(timespec="microseconds")


def content_of(row: Any) -> dict:
    """The hashed content of an audit row.

    Parameters
    ----------
    row : AuditRow
        An ``AuditRow`` or any object with its fields.

    Returns
    -------
    dict
        The fields that are hashed, times as ISO UTC strings, with the hash ``format``.
    """
    return {
        "format": FORMAT,
        "id": row.id,
        "at": _iso(row.at),
        "operator_id": row.operator_id,
        "username": row.username,
        "action": row.action,
        "entity_type": row.entity_type,
        "entity_id": row.entity_id,
        "detail": row.detail or {},
        "origin_study": row.origin_study,
        "imported_at": _iso(row.imported_at),
    }


def content_hash(row: Any) -> str:
    """SHA-256 hex of the canonical JSON of :func:`content_of`.

    Parameters
    ----------
    row : AuditRow
        An ``AuditRow`` or any object with its fields.

    Returns
    -------
    str
        64 hex digits.
    """
    doc = json.dumps(content_of(row), sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(doc.encode()).hexdigest()


def link_hash(seq: int, prev_hash: str, chash: str) -> str:
    """SHA-256 hex of ``"<seq>:<prev_hash>:<content_hash>"``.

    Parameters
    ----------
    seq : int
        The link's place in the chain (1 for the first).
    prev_hash : str
        The previous link's hash (the genesis value for the first).
    chash : str
        The row's :func:`content_hash`.

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256(f"{seq}:{prev_hash}:{chash}".encode()).hexdigest()


def history_digest(content_hashes: Iterable[str]) -> str:
    """SHA-256 of the sorted content hashes of one import's history rows.

    Parameters
    ----------
    content_hashes : iterable of str
        The rows' :func:`content_hash` values, in any order.

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256("\n".join(sorted(content_hashes)).encode()).hexdigest()


def append(s: Session, row) -> None:
    """Add ``row`` (an ``AuditRow`` with id, at, ... set) as the next link of the chain.

    Locks the chain head for the rest of the transaction; call inside a write transaction.

    Parameters
    ----------
    s : Session
        The write transaction's session.
    row : AuditRow
        The new row; its chain fields are filled in here.
    """
    from bctscan.store._models import AuditHeadRow

    head = s.scalar(select(AuditHeadRow).where(AuditHeadRow.id == HEAD_ID).with_for_update())
    if head is None:  # a database the migration left without a head (cannot happen via open)
        head = AuditHeadRow(id=HEAD_ID, seq=0, row_hash=GENESIS)
        s.add(head)
    row.origin_study = None
    row.imported_at = None
    row.seq = head.seq + 1
    row.prev_hash = head.row_hash
    row.content_hash = content_hash(row)
    row.row_hash = link_hash(row.seq, row.prev_hash, row.content_hash)
    s.add(row)
    head.seq, head.row_hash = row.seq, row.row_hash


def chain_problems(s: Session) -> tuple[list[str], str | None, int]:
    """Check the chain, the head and every import's history.

    Parameters
    ----------
    s : Session
        A session on the study's database.

    Returns
    -------
    problems : list of str
        One plain-words line per broken link, naming the audit row id.
    head_hash : str or None
        The newest link (record it elsewhere to detect a rewrite of the whole chain).
    links : int
        Rows checked in the chain.
    """
    from bctscan.store._models import AuditHeadRow, AuditRow

    problems: list[str] = []
    rows = list(s.scalars(select(AuditRow).where(AuditRow.seq.is_not(None)).order_by(AuditRow.seq)))
    purged: dict[str, set[str]] = {}  # tombstone -> audit row ids its purge event redacted
    for r in rows:
        if r.action == "purge" and isinstance(r.detail, dict) and r.redacted_by is None:
            purged.setdefault(str(r.detail.get("tombstone")), set()).update(
                r.detail.get("redacted", [])
            )

    def content_ok(r) -> bool:
        if r.redacted_by is not None:
            return r.id in purged.get(r.redacted_by, set())
        return r.content_hash == content_hash(r)

    prev: str | None = GENESIS
    expect = 1
    for r in rows:
        assert r.seq is not None  # the query above selects the chained rows only
        if r.seq != expect:
            problems.append(
                f"audit chain: row(s) {expect}..{r.seq - 1} before audit row {r.id} are "
                f"missing (deleted)"
            )
        if r.prev_hash != prev:
            problems.append(
                f"audit chain: audit row {r.id} (#{r.seq}) does not follow the row before it "
                f"(a row was deleted or edited)"
            )
        if not content_ok(r):
            problems.append(
                f"audit chain: audit row {r.id} (#{r.seq}) was edited after it was written"
            )
        elif r.row_hash != link_hash(r.seq, r.prev_hash or "", r.content_hash or ""):
            problems.append(f"audit chain: audit row {r.id} (#{r.seq}) has a forged link hash")
        prev, expect = r.row_hash, r.seq + 1
    head = s.get(AuditHeadRow, HEAD_ID)
    head_seq, head_hash = (head.seq, head.row_hash) if head is not None else (0, GENESIS)
    if head_seq != (rows[-1].seq if rows else 0):
        problems.append(
            f"audit chain: the head says {head_seq} rows, the log holds {len(rows)} "
            f"(the newest rows were deleted)"
        )
    elif head_hash != prev:
        problems.append(
            f"audit chain: the newest audit row {rows[-1].id if rows else '-'} is not the "
            f"recorded head (it was deleted, edited or replaced)"
        )

    imported: dict[str | None, list] = {}
    for r in s.scalars(select(AuditRow).where(AuditRow.seq.is_(None))):
        imported.setdefault(_iso(r.imported_at), []).append(r)
    claimed = set()
    for r in rows:
        d = r.detail if isinstance(r.detail, dict) else {}
        if r.action != "import" or "history_sha256" not in d or r.redacted_by is not None:
            continue
        when = d.get("imported_at")
        claimed.add(when)
        hist = imported.get(when, [])
        for h in hist:
            if not content_ok(h):
                problems.append(
                    f"audit history: imported audit row {h.id} was edited after the import "
                    f"(audit row {r.id})"
                )
        if (
            len(hist) != d.get("history_rows")
            or history_digest(h.content_hash or "" for h in hist) != d["history_sha256"]
        ):
            problems.append(
                f"audit history: the rows imported by audit row {r.id} were deleted or altered"
            )
    for when, hist in imported.items():
        if when not in claimed:
            problems.append(
                f"audit history: audit row {hist[0].id} claims to be imported but no import "
                f"event in the chain lists it"
            )
    return problems, (head_hash if rows else None), len(rows)


def backfill(conn) -> None:
    """Give rows written before revision 0003 their links, oldest first.

    Parameters
    ----------
    conn : sqlalchemy.engine.Connection
        The migration's connection, inside its transaction.
    """
    import sqlalchemy as sa

    t = sa.table(
        "audit_event",
        sa.column("id", sa.String),
        sa.column("at", sa.DateTime(timezone=True)),
        sa.column("operator_id", sa.Integer),
        sa.column("username", sa.String),
        sa.column("action", sa.String),
        sa.column("entity_type", sa.String),
        sa.column("entity_id", sa.String),
        sa.column("detail", sa.JSON),
        sa.column("seq", sa.BigInteger),
        sa.column("prev_hash", sa.String),
        sa.column("content_hash", sa.String),
        sa.column("row_hash", sa.String),
        sa.column("origin_study", sa.String),
        sa.column("imported_at", sa.DateTime(timezone=True)),
    )
    head = sa.table(
        "audit_head",
        sa.column("id", sa.Integer),
        sa.column("seq", sa.BigInteger),
        sa.column("row_hash", sa.String),
    )
    prev, seq = GENESIS, 0
    for r in conn.execute(sa.select(t).order_by(t.c.at, t.c.id)).all():
        seq += 1
        ch = content_hash(r)
        link = link_hash(seq, prev, ch)
        conn.execute(
            t.update()
            .where(t.c.id == r.id)
            .values(seq=seq, prev_hash=prev, content_hash=ch, row_hash=link)
        )
        prev = link
    conn.execute(head.insert().values(id=HEAD_ID, seq=seq, row_hash=prev))
