"""Read queries behind the knowledge-graph API: paginated entities and triples, one entity's neighbourhood."""

from __future__ import annotations

from sqlalchemy import func, or_, select
from sqlalchemy.orm import aliased

from app.db.engine import Database
from app.db.models import Entity, Triple
from app.kg.repository import ids_named
from app.kg.views import description_triples


def list_entities(db: Database, *, type_name: str | None, prefix: str | None, offset: int, limit: int):
    where = []
    if type_name:
        where.append(Entity.type_name == type_name)
    if prefix:  # case-sensitive like every name lookup (LIKE ignores ASCII case on SQLite, not on PostgreSQL)
        where.append(func.substr(Entity.name, 1, len(prefix)) == prefix)
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Entity).where(*where)) or 0
        rows = session.execute(select(Entity.name, Entity.type_name, Entity.session_id).where(*where)
                               .order_by(Entity.name).offset(offset).limit(limit)).all()
    return [{"name": n, "type": t, "session_id": s} for n, t, s in rows], total


def names_of_type(db: Database, type_name: str | None = None) -> list[str]:
    """The names of the graph's entities of `type_name` (None: of every type)."""
    where = [Entity.type_name == type_name] if type_name else []
    with db.read() as session:
        return list(session.scalars(select(Entity.name).where(*where)).all())


def _triples_stmt():
    h, t = aliased(Entity), aliased(Entity)
    stmt = (select(h.name, Triple.relation_name, t.name, Triple.session_id).select_from(Triple)
            .join(h, Triple.head_id == h.id).join(t, Triple.tail_id == t.id))
    return stmt, h, t


# Triples as names, built once with their parameters bound per call (building an aliased select took longer
# than running it), found through the named entities' ids (`repository.ids_named`).
_HEAD, _TAIL = aliased(Entity), aliased(Entity)
_NAMED = (select(_HEAD.name, Triple.relation_name, _TAIL.name).select_from(Triple)
          .join(_HEAD, Triple.head_id == _HEAD.id).join(_TAIL, Triple.tail_id == _TAIL.id))
_TOUCHING = _NAMED.where(or_(Triple.head_id.in_(ids_named("names")), Triple.tail_id.in_(ids_named("names"))))
_INTO = _NAMED.where(Triple.tail_id.in_(ids_named("names")))
_PARTS = _INTO.where(Triple.relation_name.in_(("Specify_Component", "Make")))
_DETAIL = (_triples_stmt()[0].where(or_(Triple.head_id.in_(ids_named("names")), Triple.tail_id.in_(ids_named("names"))))
           .order_by(Triple.id).limit(5000))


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
        rows = session.execute(_DETAIL, {"names": [name]}).all()
    as_dict = lambda x: {"head": x[0], "relation": x[1], "tail": x[2], "session_id": x[3]}  # noqa: E731
    return {"name": row[0], "type": row[1], "session_id": row[2],
            "outgoing": [as_dict(x) for x in rows if x[0] == name], "incoming": [as_dict(x) for x in rows if x[2] == name]}


def description_from_db(db: Database, task: str) -> list[tuple[str, str, str]]:
    """`views.description_triples` of a task instance, read from the graph (not from a model)."""
    with db.read() as session:
        first = session.execute(_TOUCHING, {"names": [task]}).all()
        obj = next((tl for hd, r, tl in first if r == "Include"), None)
        if obj is None:
            return []
        task_class = next((hd for hd, r, tl in first if r == "Instantiate_Task"), None)
        about = session.execute(_INTO, {"names": [n for n in (obj, task_class) if n]}).all()
        comps = [hd for hd, r, tl in about if r == "Is_Component_Of"]
        parts = session.execute(_PARTS, {"names": comps}).all() if comps else []
        return description_triples(task, [tuple(x) for x in first + about + parts])
