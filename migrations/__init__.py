"""Alembic migrations (batch mode for SQLite; also valid on PostgreSQL)."""
