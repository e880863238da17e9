"""ORM tables. Migrations in `migrations/versions` create exactly these; a test compares the two."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import Boolean, DateTime, ForeignKey, Integer, MetaData, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class EntityTypeRow(Base):
    """One entity type of the loaded schema (Table 1)."""

    __tablename__ = "entity_types"
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    description: Mapped[str] = mapped_column(Text, default="")
    closed: Mapped[bool] = mapped_column(Boolean, default=False)


class RelationRow(Base):
    """One relation of the loaded schema with its domain and range (Table 2)."""

    __tablename__ = "relations"
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    domain_type: Mapped[str] = mapped_column(ForeignKey("entity_types.name"))
    range_type: Mapped[str] = mapped_column(ForeignKey("entity_types.name"))
    is_parameter: Mapped[bool] = mapped_column(Boolean, default=False)
    description: Mapped[str] = mapped_column(Text, default="")


class LearningSession(Base):
    """A batch of triples that entered the graph together: the seed, or one upload."""

    __tablename__ = "learning_sessions"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    kind: Mapped[str] = mapped_column(String(16))  # "seed" | "upload"
    status: Mapped[str] = mapped_column(String(16))
    note: Mapped[str] = mapped_column(Text, default="")
    source_sha256: Mapped[str | None] = mapped_column(String(64), nullable=True)
    triple_count: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Entity(Base):
    __tablename__ = "entities"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    type_name: Mapped[str] = mapped_column(ForeignKey("entity_types.name"), index=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("learning_sessions.id"))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Triple(Base):
    __tablename__ = "triples"
    __table_args__ = (UniqueConstraint("head_id", "relation_name", "tail_id"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    head_id: Mapped[int] = mapped_column(ForeignKey("entities.id"))
    relation_name: Mapped[str] = mapped_column(ForeignKey("relations.name"), index=True)
    tail_id: Mapped[int] = mapped_column(ForeignKey("entities.id"), index=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("learning_sessions.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
