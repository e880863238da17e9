"""SQL functions that SQLite and PostgreSQL spell differently, as SQLAlchemy constructs compiled per dialect."""

from __future__ import annotations

from sqlalchemy.ext.compiler import compiles
from sqlalchemy.sql.functions import FunctionElement
from sqlalchemy.types import BigInteger


class epoch_seconds(FunctionElement):  # noqa: N801 - named as SQL functions are
    """Whole seconds since 1970-01-01 UTC of a `UtcDateTime` column (SQLite holds those as UTC text)."""

    type = BigInteger()
    inherit_cache = True


@compiles(epoch_seconds, "sqlite")
def _sqlite(element, compiler, **kw):
    return f"CAST(strftime('%s', {compiler.process(element.clauses, **kw)}) AS INTEGER)"


@compiles(epoch_seconds, "postgresql")
def _postgresql(element, compiler, **kw):
    return f"CAST(floor(extract(epoch FROM {compiler.process(element.clauses, **kw)})) AS BIGINT)"
