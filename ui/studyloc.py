"""Where the study is, in words, and whether one exists there (Qt-free).

The app never creates a study by opening a path: :func:`open_existing` refuses a location
that holds none with :class:`MissingStudy`, and the window asks before :func:`create` makes one.
"""

from __future__ import annotations

from pathlib import Path

from bctscan.errors import StoreError


class MissingStudy(StoreError):
    """No study at this location (the window offers to create one)."""

    def __init__(self, where: str) -> None:
        super().__init__(
            f"there is no study at {where}; choose the study's folder in File > Settings, "
            "or create a new study there"
        )
        self.where = where


def resolve(location: str) -> str:
    """The location the store will use (its default when ``location`` is empty)."""
    if location:
        return str(location)
    from bctscan.store import default_location

    return str(default_location())


def _db_file(location: str) -> Path | None:
    """The SQLite file of a folder or ``sqlite:///`` location; None for a database server."""
    loc = resolve(location)
    if "://" in loc:
        if not loc.startswith("sqlite:"):
            return None
        from sqlalchemy.engine import make_url

        db = make_url(loc).database
        return Path(db).expanduser() if db else None
    p = Path(loc).expanduser()
    return p if p.is_file() else p / "study.sqlite"


def display(location: str) -> str:
    """The location as a nurse reads it: a folder path, never a database URL (no password)."""
    loc = resolve(location)
    db = _db_file(loc)
    if db is not None:
        return str(db.parent if db.name == "study.sqlite" else db)
    from sqlalchemy.engine import make_url

    url = make_url(loc)
    return f"the study database {url.database or ''} on {url.host or 'this computer'}".replace(
        "  ", " "
    )


def exists(location: str) -> bool:
    """True when a study is there (a database server is assumed to hold one)."""
    db = _db_file(location)
    return True if db is None else db.is_file()


def open_existing(location: str):
    """Open the study at ``location`` without ever creating one.

    Raises
    ------
    MissingStudy
        Nothing there yet.
    StoreError
        Anything else the store refuses.
    """
    from bctscan.store import Study

    loc = resolve(location)
    if not exists(loc):
        raise MissingStudy(display(loc))
    import bctscan.errors as errors

    missing = getattr(errors, "StudyNotFoundError", None)
    try:
        return Study.open(loc, create=False)
    except StoreError as exc:
        if missing is not None and isinstance(exc, missing):
            raise MissingStudy(display(loc)) from None
        raise


def create(location: str):
    """Create (and open) a new, empty study at ``location``; the caller asked the user first."""
    from bctscan.store import Study

    if hasattr(Study, "create"):
        return Study.create(resolve(location))
    return Study.open(resolve(location), create=True)
