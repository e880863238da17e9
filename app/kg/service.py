"""Validating and writing triples. Everything is checked before anything is written, and a batch is
written in one transaction: all of it or none of it."""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

from sqlalchemy.orm import Session

from app.db.engine import Database
from app.db.models import Entity, LearningSession, Triple
from app.errors import SchemaViolation
from app.kg import repository as repo
from app.kg.schema import GraphSchema, PathStep
from app.kg.schema import with_article as an
from app.kg.triples_io import SourcedTriple, check_name, read_triples_file


@dataclass
class ValidatedBatch:
    triples: list[SourcedTriple]
    new_entities: dict[str, str]  # name → inferred type
    conflicts: list[str] = field(default_factory=list)  # parameter triples contradicting the graph


class Graph(Protocol):
    """What the checks ask of the graph an upload goes into (`repository.StoredGraph`, or `MemoryGraph`)."""

    def types_of(self, names: Iterable[str]) -> dict[str, str]: ...

    def neighbours(self, relation: str, names: Iterable[str], *, inverse: bool = False) -> dict[str, set[str]]: ...


class MemoryGraph:
    """A graph held in memory, entity types taken from the schema (by default: the empty graph)."""

    def __init__(self, schema: GraphSchema | None = None, triples: Iterable[tuple[str, str, str]] = ()) -> None:
        self.types: dict[str, str] = {}
        self.index: dict[tuple[str, bool], dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
        for h, r, t in triples:
            rel = schema.relation(r)
            self.types.setdefault(h, rel.domain)
            self.types.setdefault(t, rel.range)
            self.index[(r, False)][h].add(t)
            self.index[(r, True)][t].add(h)

    def types_of(self, names: Iterable[str]) -> dict[str, str]:
        return {n: self.types[n] for n in names if n in self.types}

    def neighbours(self, relation: str, names: Iterable[str], *, inverse: bool = False) -> dict[str, set[str]]:
        index = self.index.get((relation, inverse), {})
        return {n: set(index[n]) for n in names if index.get(n)}


Link = tuple[str, "SourcedTriple | None"]  # a neighbour, and the upload triple that links it (None: the graph)


class _WithUpload:
    """The graph as it would be with the upload's triples; each link says whether the graph holds it."""

    def __init__(self, graph: Graph, triples: Iterable[SourcedTriple]) -> None:
        self.graph = graph
        self.own: dict[tuple[str, bool], dict[str, list[Link]]] = defaultdict(lambda: defaultdict(list))
        for tr in triples:
            self.own[(tr.relation, False)][tr.head].append((tr.tail, tr))
            self.own[(tr.relation, True)][tr.tail].append((tr.head, tr))

    def links(self, step: PathStep, names: Iterable[str]) -> dict[str, list[Link]]:
        names = set(names)
        stored = self.graph.neighbours(step.relation, names, inverse=step.inverse)
        own = self.own.get((step.relation, step.inverse), {})
        out: dict[str, list[Link]] = {}
        for name in names:
            links: list[Link] = [(m, None) for m in sorted(stored.get(name, ()))]
            seen = {m for m, _ in links}
            for m, tr in own.get(name, ()):
                if m not in seen:
                    seen.add(m)
                    links.append((m, tr))
            if links:
                out[name] = links
        return out

    def reach(self, steps: Sequence[PathStep], starts: Iterable[str]) -> dict[str, set[str]]:
        """start → the entities the path leads it to."""
        at = {s: {s} for s in starts}
        for step in steps:
            links = self.links(step, {n for names in at.values() for n in names})
            at = {s: {m for n in names for m, _ in links.get(n, ())} for s, names in at.items()}
        return at


def validate_triples(
    schema: GraphSchema,
    triples: Sequence[SourcedTriple],
    graph: Graph | None = None,
    *,
    source: str | None = None,
) -> ValidatedBatch:
    """Check an upload against the schema and the graph it goes into (default: an empty one): relations,
    entity types (inferred from each relation's domain and range), closed vocabularies, one head per tail or
    one tail per head where the schema says so, the relations a head `requires`, candidates (`candidates_via`)
    and `one_via` paths, all over the graph plus the upload. Raises `SchemaViolation` listing every offending
    triple (by its line, or `triples[i]`); a parameter triple contradicting the graph is not a violation but a
    conflict, returned for the caller to refuse or replace. Returns the entity types the batch introduces."""
    graph = graph or MemoryGraph()
    triples = [tr if tr.where() else replace(tr, at=f"triples[{i}]") for i, tr in enumerate(triples)]
    order = {id(tr): i for i, tr in enumerate(triples)}
    problems: list[tuple[int, str]] = []

    def problem(tr: SourcedTriple, message: str) -> None:
        problems.append((order[id(tr)], f"{tr.where()}{tr}: {message}"))

    known_types = graph.types_of({n for t in triples for n in (t.head, t.tail)})
    inferred: dict[str, tuple[str, SourcedTriple]] = {}
    typed: list[SourcedTriple] = []  # the triples the structural checks below look at
    for tr in triples:
        bad = [m for m in (check_name(n) for n in (tr.head, tr.relation, tr.tail)) if m]
        if bad:  # every source is held to the same names (file parsers check them too, with the line)
            problems.append((order[id(tr)], tr.where() + "; ".join(bad)))
            continue
        rel = schema.relations.get(tr.relation)
        if rel is None:
            problem(tr, schema.unknown_relation(tr.relation))
            continue
        ok = True
        for name, need in ((tr.head, rel.domain), (tr.tail, rel.range)):
            msg = schema.check_member(need, name)
            have = known_types.get(name)
            first = inferred.get(name)
            if msg:
                problem(tr, msg)
            elif have is not None and have != need:
                problem(tr, f"{name} is {an(have)} in the graph, {tr.relation} needs {an(need)}")
            elif first is not None and first[0] != need:
                problem(tr, f"{name} would be {an(need)} here but {an(first[0])} by {first[1].where()}{first[1]}")
            else:
                inferred.setdefault(name, (need, tr))
                continue
            ok = False
        if ok:
            typed.append(tr)

    conflicts: list[str] = []
    single = _check_cardinality(schema, typed, graph, problem, conflicts)
    upload = _WithUpload(graph, single)
    anchored = _check_requires(schema, single, upload, problem)
    _check_candidates(schema, anchored, upload, problem)
    _check_one_via(schema, single, upload, order, problem)
    if problems:
        details = [m for _, m in sorted(problems, key=lambda p: p[0])]
        where = f"{source}: " if source else ""
        raise SchemaViolation(f"{where}{len(details)} triple(s) violate the {schema.name} schema", details=details)
    new = {n: t for n, (t, _) in inferred.items() if n not in known_types}
    return ValidatedBatch(list(triples), new, conflicts)


def _check_cardinality(schema, triples, graph, problem, conflicts) -> list[SourcedTriple]:
    """One head per tail / one tail per head where the schema says so; returns the triples that keep to it
    (a parameter triple contradicting the graph keeps to it: that is a conflict, in `conflicts`)."""
    refused: set[int] = set()
    for rel in schema.relations.values():
        mine = [tr for tr in triples if tr.relation == rel.name]
        for one, by_tail in ((rel.single_tail, False), (rel.one_head_per_tail, True)):
            if not one or not mine:
                continue
            key_type = rel.range if by_tail else rel.domain
            rule = f"one {rel.name} per {key_type}"
            stored = graph.neighbours(rel.name, {tr.tail if by_tail else tr.head for tr in mine}, inverse=by_tail)
            first: dict[str, SourcedTriple] = {}
            for tr in mine:
                key, value = (tr.tail, tr.head) if by_tail else (tr.head, tr.tail)
                in_graph = stored.get(key, set())
                conflict = bool(in_graph) and value not in in_graph
                if conflict and not (rel.parameter and not by_tail):
                    said = ", ".join(str(SourcedTriple(*((v, rel.name, key) if by_tail else (key, rel.name, v))))
                                     for v in sorted(in_graph))
                    problem(tr, f"a second {rel.name} for {key} (the graph has {said}); {rule}")
                    refused.add(id(tr))
                    continue
                prior = first.setdefault(key, tr)
                if (prior.head if by_tail else prior.tail) != value:
                    problem(tr, f"a second {rel.name} for {key} (also {prior.where()}{prior}); {rule}")
                    refused.add(id(tr))
                elif conflict:
                    conflicts.append(f"{tr.where()}{tr}: the graph says {rel.name} = {', '.join(sorted(in_graph))}")
    return [tr for tr in triples if id(tr) not in refused]


def _check_requires(schema, triples, upload: _WithUpload, problem) -> list[SourcedTriple]:
    """A head must have the relations its relation `requires`; returns the triples whose head has them."""
    missing: set[int] = set()
    for rel in schema.relations.values():
        mine = [tr for tr in triples if tr.relation == rel.name]
        for need in rel.requires if mine else ():
            have = upload.links(PathStep(need, False), {tr.head for tr in mine})
            for tr in mine:
                if tr.head not in have:
                    problem(tr, f"{tr.head} has no {need} triple, neither in the graph nor in this upload; "
                                f"{an(rel.name)} needs one")
                    missing.add(id(tr))
    return [tr for tr in triples if id(tr) not in missing]


def _check_candidates(schema, triples, upload: _WithUpload, problem) -> None:
    """A relation with `candidates_via` takes only a tail its path leads the head to (a component of the
    task's own object)."""
    for rel in schema.relations.values():
        mine = [tr for tr in triples if tr.relation == rel.name]
        if not rel.candidates_via or not mine:
            continue
        reached = upload.reach(rel.candidates_via, {tr.head for tr in mine})
        path = ", ".join(map(str, rel.candidates_via))
        for tr in mine:
            if tr.tail not in reached[tr.head]:
                found = ", ".join(sorted(reached[tr.head])) or "nothing"
                problem(tr, f"{tr.tail} is not a candidate: {tr.head} leads by {path} to {found} only")


def _check_one_via(schema, triples, upload: _WithUpload, order: dict[int, int], problem) -> None:
    """An entity of a type with `one_via` reaches one entity at most along that path (a task class: one object
    class). The upload triple that would make it reach a second one is named, with both paths."""
    for etype in schema.entity_types.values():
        steps = etype.one_via
        if not steps:
            continue
        last = schema.relations[steps[-1].relation]
        rule = (f"{an(etype.name)} leads by {', '.join(map(str, steps))} to one "
                f"{last.domain if steps[-1].inverse else last.range}")
        # The starts the upload touches: walk back to them from every upload triple on the path.
        starts: set[str] = set()
        for k, step in enumerate(steps):
            names = {tr.tail if step.inverse else tr.head for tr in triples if tr.relation == step.relation}
            for back in reversed(steps[:k]):
                links = upload.links(PathStep(back.relation, not back.inverse), names)
                names = {m for found in links.values() for m, _ in found}
            starts |= names
        # Every path from those starts: the start, then each entity reached with the link that reached it.
        paths: list[tuple[str, tuple[Link, ...]]] = [(s, ()) for s in sorted(starts)]
        for step in steps:
            links = upload.links(step, {path[-1][0] if path else s for s, path in paths})
            paths = [(s, path + (link,)) for s, path in paths for link in links.get(path[-1][0] if path else s, ())]
        ends: dict[str, dict[str, list[tuple[Link, ...]]]] = defaultdict(lambda: defaultdict(list))
        for s, path in paths:
            ends[s][path[-1][0]].append(path)

        def first(path: tuple[Link, ...]) -> int:  # the earliest upload triple it takes; -1: all in the graph
            return min((order[id(tr)] for _, tr in path if tr is not None), default=-1)

        for s, by_end in ends.items():
            if len(by_end) < 2:
                continue
            # What the graph says stands; for a start new to the graph, what the upload says first.
            settled = min(by_end, key=lambda e: min(map(first, by_end[e])))
            shown = min(by_end[settled], key=first)
            for end, found in by_end.items():
                found = [p for p in found if first(p) >= 0]
                if end == settled or not found:
                    continue
                path = min(found, key=first)
                closing = max((tr for _, tr in path if tr is not None), key=lambda tr: order[id(tr)])
                problem(closing, f"{s} would lead to {end} ({_via(s, path, order)}) and to {settled} ({_via(s, shown, order)}); {rule}")


def _via(start: str, path: tuple[Link, ...], order: dict[int, int]) -> str:
    """`Lift_Plier → Lift_Plier_9 → Adjustable_Wrench → Wrench: line 3, line 4` (or `: in the graph`)."""
    upload = sorted((tr for _, tr in path if tr is not None), key=lambda tr: order[id(tr)])
    where = [tr.where().rstrip(": ") for tr in upload]
    return " → ".join([start, *(m for m, _ in path)]) + ": " + (", ".join(dict.fromkeys(where)) or "in the graph")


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
        batch = validate_triples(schema, triples, repo.StoredGraph(session), source=str(path))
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
