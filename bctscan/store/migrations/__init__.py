"""The study database's schema migrations (Alembic)."""
