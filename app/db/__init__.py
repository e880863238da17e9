"""Database access: engine and sessions, ORM tables, migrations."""

from app.db.engine import Database

__all__ = ["Database"]
