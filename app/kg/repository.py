"""Queries on the knowledge-graph tables. No validation here: `app.kg.service` decides what may be written."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from sqlalchemy import bindparam, func, select
from sqlalchemy.orm import Session, aliased

from app.db.models import Entity, EntityTypeRow, LearningSession, RelationRow, Triple
from app.kg.schema import GraphSchema


def sync_schema(session: Session, schema: GraphSchema) -> None:
    """Make the entity_types and relations tables say what the schema file says (insert or update)."""
    for t in schema.entity_types.values():
        row = session.get(EntityTypeRow, t.name) or EntityTypeRow(name=t.name)
        row.description, row.closed = t.description, t.members is not None
        session.add(row)
    session.flush()
    for r in schema.relations.values():
        row = session.get(RelationRow, r.name) or RelationRow(name=r.name)
        row.domain_type, row.range_type = r.domain, r.range
        row.is_parameter, row.description = r.parameter, r.description
        session.add(row)
    session.flush()


def entity_types_of(session: Session, names: Iterable[str]) -> dict[str, str]:
    """name → type for those of `names` that exist."""
    names = list(set(names))
    found: dict[str, str] = {}
    for i in range(0, len(names), 500):  # stay under SQLite's bound-parameter limit
        chunk = names[i : i + 500]
        found.update(session.execute(select(Entity.name, Entity.type_name).where(Entity.name.in_(chunk))).all())
    return found


def entity_ids(session: Session, names: Iterable[str]) -> dict[str, int]:
    names = list(set(names))
    found: dict[str, int] = {}
    for i in range(0, len(names), 500):
        chunk = names[i : i + 500]
        found.update(session.execute(select(Entity.name, Entity.id).where(Entity.name.in_(chunk))).all())
    return found


def all_triples(session: Session, *, up_to_session: int | None = None) -> list[tuple[str, str, str]]:
    """Every triple as names, in insertion order — or only those that sessions up to `up_to_session` added."""
    return list(iter_triples(session, up_to_session=up_to_session))


def iter_triples(session: Session, *, batch: int = 2000, up_to_session: int | None = None) -> Iterator[tuple[str, str, str]]:
    h, t = aliased(Entity), aliased(Entity)
    stmt = (
        select(h.name, Triple.relation_name, t.name)
        .select_from(Triple)
        .join(h, Triple.head_id == h.id)
        .join(t, Triple.tail_id == t.id)
        .where(*([Triple.session_id <= up_to_session] if up_to_session is not None else []))
        .order_by(Triple.id)
        .execution_options(yield_per=batch)
    )
    for row in session.execute(stmt):
        yield row[0], row[1], row[2]


def iter_triple_records(session: Session, *, batch: int = 2000) -> Iterator[dict]:
    """Triples with entity types and provenance (learning session, time added)."""
    h, t = aliased(Entity), aliased(Entity)
    stmt = (
        select(h.name, h.type_name, Triple.relation_name, t.name, t.type_name, Triple.session_id, Triple.created_at)
        .select_from(Triple)
        .join(h, Triple.head_id == h.id)
        .join(t, Triple.tail_id == t.id)
        .order_by(Triple.id)
        .execution_options(yield_per=batch)
    )
    for hn, ht, r, tn, tt, sid, created in session.execute(stmt):
        yield {"head": hn, "head_type": ht, "relation": r, "tail": tn, "tail_type": tt,
               "session_id": sid, "created_at": created.isoformat()}


def existing_triples(session: Session, keys: Iterable[tuple[int, str, int]]) -> set[tuple[int, str, int]]:
    wanted = set(keys)
    if not wanted:
        return set()
    found: set[tuple[int, str, int]] = set()
    heads = sorted({h for h, _, _ in wanted})
    for i in range(0, len(heads), 500):  # through the unique (head, relation, tail) index, under SQLite's parameter limit
        rows = session.execute(select(Triple.head_id, Triple.relation_name, Triple.tail_id)
                               .where(Triple.head_id.in_(heads[i : i + 500])))
        found.update(key for key in map(tuple, rows.all()) if key in wanted)
    return found


def ids_named(param: str):
    """The ids of the entities named by the expanding bound parameter `param`, as a subquery: a statement that
    selects triples by them reaches the (head, relation) or (tail, relation) index (a condition on the joined
    entity names reads every triple, or every triple of the relation)."""
    return select(Entity.id).where(Entity.name.in_(bindparam(param, expanding=True)))


def _neighbours_stmt(inverse: bool):
    """(near name, far name) of the triples of relation :relation whose near end is one of :names — near is the
    tail with `inverse`, else the head."""
    h, t = aliased(Entity), aliased(Entity)
    near, far = (t, h) if inverse else (h, t)
    near_id = Triple.tail_id if inverse else Triple.head_id
    return (select(near.name, far.name).select_from(Triple).join(h, Triple.head_id == h.id)
            .join(t, Triple.tail_id == t.id).where(Triple.relation_name == bindparam("relation"),
                                                   near_id.in_(ids_named("names"))))


# Built once: an upload's checks ask ~20 of these, and building an aliased select took longer than running it.
_NEIGHBOURS = {inverse: _neighbours_stmt(inverse) for inverse in (False, True)}


def neighbours(session: Session, relation: str, names: Iterable[str], *, inverse: bool = False) -> dict[str, set[str]]:
    """name → the tails of its `relation` triples (with `inverse`: the heads of the triples it is the tail of)."""
    names = sorted(set(names))
    out: dict[str, set[str]] = {}
    for i in range(0, len(names), 500):  # stay under SQLite's bound-parameter limit
        for a, b in session.execute(_NEIGHBOURS[inverse], {"relation": relation, "names": names[i : i + 500]}).all():
            out.setdefault(a, set()).add(b)
    return out


class StoredGraph:
    """The stored graph as the upload checks see it (`app.kg.service.Graph`): asked only about the entities
    the checks reach, each question once."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self._seen: dict[tuple[str, bool], dict[str, set[str]]] = {}

    def types_of(self, names: Iterable[str]) -> dict[str, str]:
        return entity_types_of(self.session, names)

    def neighbours(self, relation: str, names: Iterable[str], *, inverse: bool = False) -> dict[str, set[str]]:
        seen = self._seen.setdefault((relation, inverse), {})
        names = set(names)
        missing = names - seen.keys()
        if missing:
            found = neighbours(self.session, relation, missing, inverse=inverse)
            seen.update({n: found.get(n, set()) for n in missing})
        return {n: seen[n] for n in names if seen[n]}


def count_entities_by_type(session: Session) -> dict[str, int]:
    return dict(session.execute(select(Entity.type_name, func.count()).group_by(Entity.type_name)).all())


def count_triples_by_relation(session: Session) -> dict[str, int]:
    return dict(session.execute(select(Triple.relation_name, func.count()).group_by(Triple.relation_name)).all())


def find_seed_session(session: Session, sha256: str) -> LearningSession | None:
    return session.scalars(
        select(LearningSession).where(LearningSession.kind == "seed", LearningSession.source_sha256 == sha256)
    ).first()
