"""Read queries behind the knowledge-graph API: paginated entities and triples, one entity's neighbourhood."""

from __future__ import annotations

from sqlalchemy import func, or_, select
from sqlalchemy.orm import aliased

from app.db.engine import Database
from app.db.models import Entity, Triple


def list_entities(db: Database, *, type_name: str | None, prefix: str | None, offset: int, limit: int):
    where = []
    if type_name:
        where.append(Entity.type_name == type_name)
    if prefix:
        escaped = prefix.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
        where.append(Entity.name.like(f"{escaped}%", escape="\\"))
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Entity).where(*where)) or 0
        rows = session.execute(select(Entity.name, Entity.type_name, Entity.session_id).where(*where)
                               .order_by(Entity.name).offset(offset).limit(limit)).all()
    return [{"name": n, "type": t, "session_id": s} for n, t, s in rows], total


def _triples_stmt():
    h, t = aliased(Entity), aliased(Entity)
    stmt = (select(h.name, Triple.relation_name, t.name, Triple.session_id).select_from(Triple)
            .join(h, Triple.head_id == h.id).join(t, Triple.tail_id == t.id))
    return stmt, h, t


def list_triples(db: Database, *, head=None, relation=None, tail=None, session_id=None, offset=0, limit=100):
    stmt, h, t = _triples_stmt()
    where = []
    if head:
        where.append(h.name == head)
    if relation:
        where.append(Triple.relation_name == relation)
    if tail:
        where.append(t.name == tail)
    if session_id is not None:
        where.append(Triple.session_id == session_id)
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(stmt.where(*where).subquery())) or 0
        rows = session.execute(stmt.where(*where).order_by(Triple.id).offset(offset).limit(limit)).all()
    return [{"head": a, "relation": r, "tail": b, "session_id": s} for a, r, b, s in rows], total


def entity_detail(db: Database, name: str) -> dict | None:
    with db.read() as session:
        row = session.execute(select(Entity.name, Entity.type_name, Entity.session_id).where(Entity.name == name)).first()
        if row is None:
            return None
        stmt, h, t = _triples_stmt()
        rows = session.execute(stmt.where(or_(h.name == name, t.name == name)).order_by(Triple.id).limit(5000)).all()
    as_dict = lambda x: {"head": x[0], "relation": x[1], "tail": x[2], "session_id": x[3]}  # noqa: E731
    return {"name": row[0], "type": row[1], "session_id": row[2],
            "outgoing": [as_dict(x) for x in rows if x[0] == name], "incoming": [as_dict(x) for x in rows if x[2] == name]}
