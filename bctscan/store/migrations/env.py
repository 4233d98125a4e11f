"""Alembic environment.

bctscan runs migrations itself (:func:`bctscan.store._db.upgrade`, called by ``Study.open``),
passing an open connection in ``config.attributes["connection"]``. For writing a new
migration by hand, ``alembic -c bctscan/store/alembic.ini revision --autogenerate -m "..."``
works too: it connects to ``-x url=...`` or ``$BCTSCAN_STORE`` (a study folder or URL).
"""

import os
from pathlib import Path

from alembic import context

from bctscan.store._models import Base


def _run(connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=Base.metadata,
        render_as_batch=connection.dialect.name == "sqlite",
        compare_type=True,
    )
    with context.begin_transaction():
        context.run_migrations()


connection = context.config.attributes.get("connection")
if connection is not None:
    _run(connection)
else:  # pragma: no cover - developer use from the alembic command line
    from sqlalchemy import create_engine

    loc = context.get_x_argument(as_dictionary=True).get("url") or os.environ.get(
        "BCTSCAN_STORE", ""
    )
    if not loc:
        raise SystemExit("give the study with -x url=... or $BCTSCAN_STORE")
    url = loc if "://" in loc else f"sqlite:///{Path(loc).expanduser() / 'study.sqlite'}"
    with create_engine(url).begin() as conn:
        _run(conn)
