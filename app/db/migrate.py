"""Alembic migrations run programmatically from the top-level `migrations/` package."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory

import migrations
from app.db.engine import Database
from app.errors import IrmkgError


class RevisionError(IrmkgError):
    """The database is at a migration revision this code does not know (newer code wrote it)."""

    code = "database_revision"


def alembic_config(db: Database) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(Path(migrations.__file__).resolve().parent))
    cfg.attributes["engine"] = db._writer  # migrations run in immediate transactions too
    return cfg


def current_revision(db: Database) -> str | None:
    with db.engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def _scripts() -> ScriptDirectory:
    return ScriptDirectory(str(Path(migrations.__file__).resolve().parent))


def head_revision(db: Database | None = None) -> str | None:
    return _scripts().get_current_head()


def is_known(revision: str | None) -> bool:
    """Whether this code's migrations have `revision` (None, an empty database, is known)."""
    if revision is None:
        return True
    return revision in {script.revision for script in _scripts().walk_revisions()}


def check_known(revision: str | None, what: str) -> None:
    if not is_known(revision):
        raise RevisionError(f"{what} is at migration revision {revision!r}, which this code does not have (its newest "
                            f"is {head_revision()!r}): it was written by a newer version of irmkg. Run that version, "
                            "or restore a backup taken with this one (`irmkg db restore`).")


def upgrade(db: Database, revision: str = "head") -> None:
    command.upgrade(alembic_config(db), revision)


def downgrade(db: Database, revision: str) -> None:
    command.downgrade(alembic_config(db), revision)


def ensure_current(db: Database) -> None:
    """Automatic upgrade on first use: bring the database to the newest revision if it is behind; refuse one
    at a revision this code does not know (a newer version migrated it) instead of failing inside Alembic."""
    current = current_revision(db)
    check_known(current, "the database")
    if current != head_revision(db):
        upgrade(db)
