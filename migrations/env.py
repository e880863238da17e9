"""Alembic environment: the engine comes from the caller (app.db.migrate) or from IRMKG settings."""

from __future__ import annotations

from alembic import context

from app.db.models import Base

config = context.config
target_metadata = Base.metadata


def _engine():
    engine = config.attributes.get("engine")
    if engine is None:
        from app.config import get_settings
        from app.db.engine import Database

        engine = Database.from_settings(get_settings())._writer
    return engine


def run_migrations_online() -> None:
    with _engine().connect() as connection:
        sqlite = connection.dialect.name == "sqlite"
        if sqlite:
            # Batch mode copies a table and drops the old one; with foreign keys enforced, dropping a table
            # others refer to fails (`irmkg db downgrade base` on a seeded database did). The pragma only
            # takes effect outside a transaction, so it goes to the driver before the migration's BEGIN;
            # the references are checked once the migrations are done, inside their transaction.
            connection.connection.driver_connection.execute("PRAGMA foreign_keys=OFF")
        try:
            context.configure(
                connection=connection,
                target_metadata=target_metadata,
                render_as_batch=True,  # SQLite cannot ALTER most things; batch mode copies the table
            )
            with context.begin_transaction():
                context.run_migrations()
                if sqlite:
                    broken = connection.exec_driver_sql("PRAGMA foreign_key_check").fetchall()
                    if broken:
                        raise RuntimeError(f"the migration leaves rows with dangling references: {broken[:5]}")
        finally:
            if sqlite:
                connection.rollback()  # nothing is open after a commit; this ends any failed transaction
                connection.connection.driver_connection.execute("PRAGMA foreign_keys=ON")


if context.is_offline_mode():
    raise SystemExit("offline (SQL script) migrations are not supported; run `irmkg db upgrade`")
run_migrations_online()
