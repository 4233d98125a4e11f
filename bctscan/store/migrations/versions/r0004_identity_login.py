"""Identity at rest, login throttling and placement records.

``patient_identity`` keeps the identifying fields only sealed (``sealed``: AES-GCM with the
identity key kept outside the study, ``key_id``: that key's fingerprint); identities stored
in plain text by earlier revisions are sealed here and their plain columns dropped (SQLite
overwrites the freed pages: ``secure_delete``). The key is the one the study records, else
the admin's key file (created, 0600, if there is none yet: see
:mod:`bctscan.store._identity`). ``login_throttle`` counts failed logins per user name.
Placements are recorded in the archive's intent files, not in the database.

Revision ID: 0004
Revises: 0003
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

TS = sa.DateTime(timezone=True)


def _key(conn, *, create: bool):
    from bctscan.store import _identity as idk

    recorded = conn.execute(
        sa.text("SELECT value FROM study_meta WHERE key = :k"), {"k": idk.META_KEY}
    ).scalar()
    key = idk.load_key()
    if key is None:
        if recorded is not None or not create:
            raise idk.locked_error(": the study's identities cannot be converted without it")
        key = idk.create_key()
    if recorded is None:
        conn.execute(
            sa.text("INSERT INTO study_meta (key, value) VALUES (:k, :v)"),
            {"k": idk.META_KEY, "v": idk.key_id(key)},
        )
    elif recorded != idk.key_id(key):
        raise idk.locked_error(" (the key file found is not this study's key)")
    return key


def _date(v):
    import datetime as dt

    if v is None or isinstance(v, dt.date):
        return v
    return dt.date.fromisoformat(str(v)[:10])


def upgrade() -> None:
    """Apply this revision."""
    from bctscan.store import _identity as idk

    conn = op.get_bind()
    if conn.dialect.name == "sqlite":
        conn.exec_driver_sql("PRAGMA secure_delete = ON")
    op.create_table(
        "login_throttle",
        sa.Column("username", sa.String(64), primary_key=True),
        sa.Column("failures", sa.Integer, nullable=False),
        sa.Column("last_failure_at", TS, nullable=True),
        sa.Column("locked_until", TS, nullable=True),
        sa.Column("locked_out_at", TS, nullable=True),
    )
    with op.batch_alter_table("patient_identity") as batch:
        batch.add_column(sa.Column("sealed", sa.Text, nullable=True))
        batch.add_column(sa.Column("key_id", sa.String(32), nullable=True))
    rows = conn.execute(
        sa.text("SELECT patient_id, name, birth_date, hospital_number FROM patient_identity")
    ).fetchall()
    if rows:
        key = _key(conn, create=True)
        kid = idk.key_id(key)
        for pid, name, birth_date, mrn in rows:
            conn.execute(
                sa.text(
                    "UPDATE patient_identity SET sealed = :s, key_id = :k, name = NULL, "
                    "birth_date = NULL, hospital_number = NULL WHERE patient_id = :p"
                ),
                {"s": idk.seal(key, pid, name, _date(birth_date), mrn), "k": kid, "p": pid},
            )
    with op.batch_alter_table("patient_identity") as batch:
        batch.drop_column("name")
        batch.drop_column("birth_date")
        batch.drop_column("hospital_number")
        batch.alter_column("sealed", existing_type=sa.Text, nullable=False)
        batch.alter_column("key_id", existing_type=sa.String(32), nullable=False)


def downgrade() -> None:
    """Revert this revision."""
    from bctscan.store import _identity as idk

    conn = op.get_bind()
    with op.batch_alter_table("patient_identity") as batch:
        batch.add_column(sa.Column("name", sa.String(200), nullable=True))
        batch.add_column(sa.Column("birth_date", sa.Date, nullable=True))
        batch.add_column(sa.Column("hospital_number", sa.String(64), nullable=True))
    rows = conn.execute(sa.text("SELECT patient_id, sealed FROM patient_identity")).fetchall()
    if rows:
        key = _key(conn, create=False)
        for pid, sealed in rows:
            name, birth_date, mrn = idk.unseal(key, pid, sealed)
            conn.execute(
                sa.text(
                    "UPDATE patient_identity SET name = :n, birth_date = :b, "
                    "hospital_number = :h WHERE patient_id = :p"
                ),
                {"n": name, "b": birth_date, "h": mrn, "p": pid},
            )
    with op.batch_alter_table("patient_identity") as batch:
        batch.drop_column("sealed")
        batch.drop_column("key_id")
    op.drop_table("login_throttle")
