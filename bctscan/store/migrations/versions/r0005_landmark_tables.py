"""Landmarks in their own tables.

A visit's landmarks were a JSON document in the key/value table (``study_meta``, key
``landmarks:<visit id>``). Here they get ``landmark_set`` (one per visit: the surface, who
saved it and when, the rest of the document) and ``landmark`` (one row per point: x, y, z in
mm, the midline plane's normal, auto/manual, confidence, who placed it and when), and every
stored document is moved over and its key/value row deleted. Documents of visits no longer
in the study (purged) are deleted; one that cannot be read as a landmark set is left where
it is, untouched.

Revision ID: 0005
Revises: 0004
"""

import datetime as dt
import json
import logging
import math

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

log = logging.getLogger(__name__)

TS = sa.DateTime(timezone=True)
PREFIX = "landmarks:"


def _xyz(v, what: str) -> list[float]:
    out = [float(c) for c in v]
    if len(out) != 3 or not all(math.isfinite(c) for c in out):
        raise ValueError(f"{what} is not three finite numbers")
    return out


def _rows(visit_id: str, record: dict, placed_by, placed_at) -> tuple[dict, list[dict]]:
    """The ``landmark_set`` row and ``landmark`` rows of one stored document."""
    doc = dict(record["landmarks"])
    points = doc.pop("landmarks")
    midline = doc.pop("midline", None)
    base = {"visit_id": visit_id, "placed_by": placed_by, "placed_at": placed_at}
    rows = []
    for name, p in points.items():
        x, y, z = _xyz(p["position_mm"], name)
        rows.append(
            {
                **base,
                "name": str(name),
                "x_mm": x,
                "y_mm": y,
                "z_mm": z,
                "normal_x": None,
                "normal_y": None,
                "normal_z": None,
                "method": str(p.get("source", "auto")),
                "confidence": float(p["confidence"]) if p.get("confidence") is not None else None,
            }
        )
    if midline is not None:
        x, y, z = _xyz(midline["point_mm"], "midline")
        nx, ny, nz = _xyz(midline["normal"], "midline normal")
        rows.append(
            {
                **base,
                "name": "midline",
                "x_mm": x,
                "y_mm": y,
                "z_mm": z,
                "normal_x": nx,
                "normal_y": ny,
                "normal_z": nz,
                "method": str(midline.get("source", "auto")),
                "confidence": float(midline["confidence"])
                if midline.get("confidence") is not None
                else None,
            }
        )
    if any(r["method"] not in ("auto", "manual") for r in rows):
        raise ValueError("a landmark is neither auto nor manual")
    landmark_set = {
        **base,
        "reconstruction_id": record.get("reconstruction_id"),
        "extra": doc,
    }
    return landmark_set, rows


def upgrade() -> None:
    """Apply this revision."""
    op.create_table(
        "landmark_set",
        sa.Column("visit_id", sa.String(32), sa.ForeignKey("visit.id"), primary_key=True),
        sa.Column(
            "reconstruction_id", sa.String(32), sa.ForeignKey("reconstruction.id"), nullable=True
        ),
        sa.Column("placed_by", sa.Integer, sa.ForeignKey("operator.id"), nullable=True),
        sa.Column("placed_at", TS, nullable=False),
        sa.Column("extra", sa.JSON, nullable=False),
    )
    op.create_table(
        "landmark",
        sa.Column(
            "visit_id", sa.String(32), sa.ForeignKey("landmark_set.visit_id"), primary_key=True
        ),
        sa.Column("name", sa.String(32), primary_key=True),
        sa.Column("x_mm", sa.Float, nullable=False),
        sa.Column("y_mm", sa.Float, nullable=False),
        sa.Column("z_mm", sa.Float, nullable=False),
        sa.Column("normal_x", sa.Float, nullable=True),
        sa.Column("normal_y", sa.Float, nullable=True),
        sa.Column("normal_z", sa.Float, nullable=True),
        sa.Column("method", sa.String(8), nullable=False),
        sa.Column("confidence", sa.Float, nullable=True),
        sa.Column("placed_by", sa.Integer, sa.ForeignKey("operator.id"), nullable=True),
        sa.Column("placed_at", TS, nullable=False),
        sa.CheckConstraint("method IN ('auto', 'manual')", name="ck_landmark_method"),
    )
    conn = op.get_bind()
    stored = conn.execute(
        sa.text("SELECT key, value FROM study_meta WHERE key LIKE :p"), {"p": PREFIX + "%"}
    ).fetchall()
    if not stored:
        return
    visits = set(conn.execute(sa.text("SELECT id FROM visit")).scalars())
    recons = set(conn.execute(sa.text("SELECT id FROM reconstruction")).scalars())
    operators: dict[str, int] = {
        name: oid for name, oid in conn.execute(sa.text("SELECT username, id FROM operator"))
    }
    set_table = sa.table(
        "landmark_set",
        *(sa.column(c) for c in ("visit_id", "reconstruction_id", "placed_by")),
        sa.column("placed_at", TS),
        sa.column("extra", sa.JSON),
    )
    landmark_table = sa.table(
        "landmark",
        *(
            sa.column(c)
            for c in (
                "visit_id",
                "name",
                "x_mm",
                "y_mm",
                "z_mm",
                "normal_x",
                "normal_y",
                "normal_z",
                "method",
                "confidence",
                "placed_by",
            )
        ),
        sa.column("placed_at", TS),
    )
    for key, value in stored:
        visit_id = key[len(PREFIX) :]
        if visit_id not in visits:  # the visit was purged: its landmarks go with it
            conn.execute(sa.text("DELETE FROM study_meta WHERE key = :k"), {"k": key})
            continue
        try:
            record = json.loads(value)
            at = dt.datetime.fromisoformat(record["placed_at"])
            placed_at = at if at.tzinfo else at.replace(tzinfo=dt.UTC)
            landmark_set, rows = _rows(
                visit_id, record, operators.get(record.get("placed_by")), placed_at
            )
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            log.warning("landmarks of visit %s not moved (%s); left in study_meta", visit_id, exc)
            continue
        if landmark_set["reconstruction_id"] not in recons:
            landmark_set["reconstruction_id"] = None
        conn.execute(set_table.insert().values(**landmark_set))
        if rows:
            conn.execute(landmark_table.insert(), rows)
        conn.execute(sa.text("DELETE FROM study_meta WHERE key = :k"), {"k": key})


def downgrade() -> None:
    """Revert this revision: every landmark set back to its key/value document."""
    conn = op.get_bind()
    names: dict[int, str] = {
        oid: name for oid, name in conn.execute(sa.text("SELECT id, username FROM operator"))
    }
    sets = conn.execute(
        sa.text("SELECT visit_id, reconstruction_id, placed_by, placed_at, extra FROM landmark_set")
    ).fetchall()
    for visit_id, rid, placed_by, stored_at, extra in sets:
        doc = dict(json.loads(extra) if isinstance(extra, str) else extra or {})
        doc["landmarks"] = {}
        for name, x, y, z, nx, ny, nz, method, confidence in conn.execute(
            sa.text(
                "SELECT name, x_mm, y_mm, z_mm, normal_x, normal_y, normal_z, method, "
                "confidence FROM landmark WHERE visit_id = :v ORDER BY name"
            ),
            {"v": visit_id},
        ):
            if nx is None:
                doc["landmarks"][name] = {
                    "position_mm": [x, y, z],
                    "confidence": confidence,
                    "source": method,
                }
            else:
                doc[name] = {
                    "point_mm": [x, y, z],
                    "normal": [nx, ny, nz],
                    "confidence": confidence,
                    "source": method,
                }
        at = dt.datetime.fromisoformat(stored_at) if isinstance(stored_at, str) else stored_at
        at = at if at.tzinfo else at.replace(tzinfo=dt.UTC)
        record = {
            "landmarks": doc,
            "placed_by": names.get(placed_by),
            "placed_at": at.astimezone(dt.UTC).isoformat(),
            "reconstruction_id": rid,
        }
        conn.execute(
            sa.text("INSERT INTO study_meta (key, value) VALUES (:k, :v)"),
            {"k": PREFIX + visit_id, "v": json.dumps(record, sort_keys=True)},
        )
    op.drop_table("landmark")
    op.drop_table("landmark_set")
