"""Validating and writing triples. Everything is checked before anything is written, and a batch is
written in one transaction: all of it or none of it."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sqlalchemy.orm import Session

from app.db.engine import Database
from app.db.models import Entity, LearningSession, Triple
from app.errors import SchemaViolation
from app.kg import repository as repo
from app.kg.schema import GraphSchema
from app.kg.triples_io import SourcedTriple, check_name, read_triples_file


@dataclass
class ValidatedBatch:
    triples: list[SourcedTriple]
    new_entities: dict[str, str]  # name → inferred type
    conflicts: list[str] = field(default_factory=list)  # parameter triples contradicting the graph


def validate_triples(
    schema: GraphSchema,
    triples: Sequence[SourcedTriple],
    known_types: dict[str, str],
    known_parameters: dict[str, dict[str, set[str]]] | None = None,
) -> ValidatedBatch:
    """Check relations, entity types (inferred from each relation's domain and range), closed
    vocabularies, and that a parameter relation gives one answer per task. Raises `SchemaViolation`
    listing every offending triple; returns the entity types the batch introduces."""
    problems: list[str] = []
    inferred: dict[str, tuple[str, SourcedTriple]] = {}
    for i, tr in enumerate(triples):
        bad = [m for m in (check_name(n) for n in (tr.head, tr.relation, tr.tail)) if m]
        if bad:  # every source is held to the same names (file parsers check them too, with the line)
            problems.append(f"{tr.where() or f'triples[{i}]: '}" + "; ".join(bad))
            continue
        rel = schema.relations.get(tr.relation)
        if rel is None:
            problems.append(f"{tr.where()}{tr}: unknown relation {tr.relation!r}")
            continue
        for name, need in ((tr.head, rel.domain), (tr.tail, rel.range)):
            msg = schema.check_member(need, name)
            if msg:
                problems.append(f"{tr.where()}{tr}: {msg}")
                continue
            have = known_types.get(name)
            if have is not None and have != need:
                problems.append(f"{tr.where()}{tr}: {name} is a {have} in the graph, {tr.relation} needs a {need}")
                continue
            first = inferred.get(name)
            if first is not None and first[0] != need:
                problems.append(
                    f"{tr.where()}{tr}: {name} would be a {need} here but a {first[0]} by {first[1].where()}{first[1]}"
                )
                continue
            inferred.setdefault(name, (need, tr))
    conflicts: list[str] = []
    known_parameters = known_parameters or {}
    for rel in schema.parameter_relations:
        seen: dict[str, SourcedTriple] = {}
        graph_values = known_parameters.get(rel.name, {})
        for tr in triples:
            if tr.relation != rel.name:
                continue
            prior = seen.get(tr.head)
            if prior is not None and prior.tail != tr.tail:
                problems.append(f"{tr.where()}{tr}: a second {rel.name} for {tr.head} (also {prior.where()}{prior})")
            seen.setdefault(tr.head, tr)
            other = graph_values.get(tr.head, set()) - {tr.tail}
            if other:
                conflicts.append(f"{tr.where()}{tr}: the graph says {rel.name} = {', '.join(sorted(other))}")
    if problems:
        raise SchemaViolation(f"{len(problems)} triple(s) violate the {schema.name} schema", details=problems)
    new = {n: t for n, (t, _) in inferred.items() if n not in known_types}
    return ValidatedBatch(list(triples), new, conflicts)


def write_batch(session: Session, batch: ValidatedBatch, learning_session: LearningSession) -> int:
    """Insert the batch's new entities and the triples not yet in the graph; returns how many were new."""
    for name, type_name in sorted(batch.new_entities.items()):
        session.add(Entity(name=name, type_name=type_name, session_id=learning_session.id))
    session.flush()
    ids = repo.entity_ids(session, {n for t in batch.triples for n in (t.head, t.tail)})
    keys = list(dict.fromkeys((ids[t.head], t.relation, ids[t.tail]) for t in batch.triples))
    present = repo.existing_triples(session, keys)
    fresh = [k for k in keys if k not in present]
    session.add_all(Triple(head_id=h, relation_name=r, tail_id=t, session_id=learning_session.id) for h, r, t in fresh)
    session.flush()
    return len(fresh)


@dataclass(frozen=True)
class SeedResult:
    session_id: int | None
    added: int
    total: int


def load_seed(db: Database, schema: GraphSchema, path: Path) -> SeedResult:
    """Load the seed graph: idempotent (only missing triples are added) and all-or-nothing."""
    path = Path(path)
    triples = read_triples_file(path)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    with db.write() as session:
        repo.sync_schema(session, schema)
        names = {n for t in triples for n in (t.head, t.tail)}
        params = {r.name: repo.parameter_values(session, r.name) for r in schema.parameter_relations}
        batch = validate_triples(schema, triples, repo.entity_types_of(session, names), params)
        if batch.conflicts:
            raise SchemaViolation(
                f"{path}: the seed contradicts parameter triples already in the graph", details=batch.conflicts
            )
        existing = repo.find_seed_session(session, sha)
        if existing is not None:
            return SeedResult(existing.id, 0, len(triples))
        ls = LearningSession(kind="seed", status="loaded", note=f"seed graph {path.name}", source_sha256=sha)
        session.add(ls)
        session.flush()
        added = write_batch(session, batch, ls)
        ls.triple_count = added
        return SeedResult(ls.id, added, len(triples))


def graph_stats(db: Database) -> dict[str, dict[str, int]]:
    """Entity counts by type and triple counts by relation (the JSON form of `irmkg kg stats --json`)."""
    with db.read() as session:
        return {"entities": repo.count_entities_by_type(session), "triples": repo.count_triples_by_relation(session)}


def export_lines(db: Database, fmt: str) -> Iterator[str]:
    """The whole graph, streamed: TSV (`head relation tail`, re-importable) or JSON lines with provenance."""
    with db.read() as session:
        if fmt == "tsv":
            yield "head\trelation\ttail\n"
            for h, r, t in repo.iter_triples(session):
                yield f"{h}\t{r}\t{t}\n"
            return
        for rec in repo.iter_triple_records(session):
            yield json.dumps(rec) + "\n"
