"""The PostgreSQL roles of docs/store.md, run as written: a researcher's database role is
refused identity by the server; the clinic role reads it. Real PostgreSQL only (skips
without ``BCTSCAN_TEST_POSTGRES_URL``)."""

from __future__ import annotations

import re
import uuid
from pathlib import Path

import pytest
from sqlalchemy import create_engine, select, text
from sqlalchemy.engine import make_url

from bctscan.errors import StoreError
from bctscan.store import Identity, Study
from bctscan.store._models import IdentityRow
from tests.store.store_helpers import PASSWORD

DOC = Path(__file__).resolve().parents[2] / "docs" / "store.md"


def _roles_sql() -> str:
    section = DOC.read_text().split("## PostgreSQL roles", 1)[1]
    blocks = re.findall(r"```sql\n(.*?)```", section, re.S)
    return next(b for b in blocks if "CREATE SCHEMA bct_identity" in b)


def test_research_role_cannot_read_identity(pg_url, tmp_path):
    url = make_url(pg_url)
    tag = uuid.uuid4().hex[:8]
    clinic, research = f"bct_clinic_{tag}", f"bct_research_{tag}"
    names = {
        "bct_owner": url.username,
        "bct_clinic": clinic,
        "bct_research": research,
        "bct": url.database,
    }
    sql = re.sub(
        r"\b(bct_owner|bct_clinic|bct_research|bct)\b(?![_.])",
        lambda m: f'"{names[m.group(1)]}"',
        _roles_sql(),
    )
    with Study.create(pg_url, archive=tmp_path / "archive") as s:
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        s.add_operator("nurse", PASSWORD, "nurse")
        s.add_operator("researcher", PASSWORD, "researcher")
        s.find_or_create_patient("PG-1", Identity(name="Ilse Marchetti", hospital_number="H-55"))
    owner = create_engine(pg_url, isolation_level="AUTOCOMMIT")
    try:
        with owner.connect() as conn:
            for stmt in filter(str.strip, sql.split(";")):
                conn.execute(text(stmt))
        as_research = url.set(username=research, password=None).render_as_string(
            hide_password=False
        )
        as_clinic = url.set(username=clinic, password=None).render_as_string(hide_password=False)
        with Study.open(as_research) as r:
            r.login("researcher", PASSWORD)
            (p,) = r.patients()
            r.add_visit(p, "follow-up")  # everything else works
            with pytest.raises(StoreError, match="permission denied|does not exist"):
                r._tx(lambda s: list(s.scalars(select(IdentityRow))), write=False)
            r.login("nurse", PASSWORD)  # even a nurse's login on a research machine
            with pytest.raises(StoreError, match="permission denied|does not exist"):
                r.identity(p)
            assert r.verify().ok
        with Study.open(as_clinic) as c:
            c.login("nurse", PASSWORD)
            assert c.identity(c.find_patient("PG-1")).name == "Ilse Marchetti"
    finally:
        with owner.connect() as conn:
            for role in (clinic, research):
                conn.execute(text(f'DROP OWNED BY "{role}"'))
        owner.dispose()
        admin = create_engine(url.set(database="postgres"), isolation_level="AUTOCOMMIT")
        with admin.connect() as conn:
            conn.execute(
                text(f'REVOKE ALL ON DATABASE "{url.database}" FROM "{clinic}", "{research}"')
            )
            for role in (clinic, research):
                conn.execute(text(f'DROP OWNED BY "{role}"'))
                conn.execute(text(f'DROP ROLE IF EXISTS "{role}"'))
        admin.dispose()
