"""Ranking the candidates of a parameter relation, for known task instances and — through fold-in — for
objects and tasks the model has never seen."""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass

import torch
from torch import Tensor

from app.kge.graph import IndexedGraph, Triple
from app.kge.model import HakeModel


class CandidateIndex:
    """Candidates per (head, parameter relation): the relation's range type, narrowed by `candidates_via`
    (e.g. Which_Component: only the components of the task's object instance)."""

    def __init__(self, graph: IndexedGraph, triples: Tensor) -> None:
        self.graph = graph
        self.out: dict[tuple[int, int], list[int]] = defaultdict(list)
        self.inc: dict[tuple[int, int], list[int]] = defaultdict(list)
        self.add(triples.tolist())
        _, self.range_pool = graph.type_pools()

    def add(self, rows: Iterable[tuple[int, int, int]]) -> None:
        for h, r, t in rows:
            self.out[(h, r)].append(t)
            self.inc[(t, r)].append(h)

    def candidates(self, head: int, relation: str, *, extra: CandidateIndex | None = None) -> list[int]:
        rel = self.graph.schema.relations[relation]
        rid = self.graph.relation_id[relation]
        pool = self.range_pool[rid].tolist()
        if not rel.candidates_via:
            return pool
        frontier = {head}
        for step in rel.candidates_via:
            sid = self.graph.relation_id[step.relation]
            tables = [self.inc if step.inverse else self.out]
            if extra is not None:
                tables.append(extra.inc if step.inverse else extra.out)
            frontier = {n for f in frontier for tab in tables for n in tab.get((f, sid), [])}
        allowed = set(pool) if extra is None else set(pool) | set(extra.range_pool[rid].tolist())
        return sorted(frontier & allowed)


@dataclass
class Ranked:
    """One parameter relation's answer: candidates best first, with scores and softmax probabilities."""

    names: list[str]
    scores: list[float]
    probabilities: list[float]


class Predictor:
    """Answers parameter queries from a trained model; never changes it."""

    def __init__(self, graph: IndexedGraph, model: HakeModel, triples: Iterable[Triple]) -> None:
        self.graph, self.model = graph, model
        self.index = CandidateIndex(graph, graph.index(triples))

    @torch.no_grad()
    def rank(self, head: int, queries: list[tuple[str, list[int]]], entity: Tensor, names: list[str]) -> dict[str, Ranked]:
        """Each (relation, candidate ids) query ranked for `head`, all scored in one batched call: a known
        task's three parameters cost one pass over ~20 candidates, not three."""
        ids = [c for _, cands in queries for c in cands]
        if ids:
            rel = torch.tensor([self.graph.relation_id[r] for r, cands in queries for _ in cands], dtype=torch.long)
            flat = self.model.score_embeddings(entity[head][None, None], self.model.relation[rel][None],
                                               entity[torch.tensor(ids, dtype=torch.long)][None]).squeeze(0).tolist()
        out, at = {}, 0
        for relation, cands in queries:
            scores, at = flat[at:at + len(cands)] if cands else [], at + len(cands)
            order = sorted(range(len(cands)), key=scores.__getitem__, reverse=True)
            top = max(scores, default=0.0)
            weights = [math.exp(s - top) for s in scores]
            total = sum(weights)
            out[relation] = Ranked([names[cands[i]] for i in order], [scores[i] for i in order],
                                   [weights[i] / total for i in order])
        return out

    def predict(self, task_instance: str, relations: Iterable[str]) -> dict[str, Ranked]:
        head = self.graph.entity_id[task_instance]
        return self.rank(head, [(r, self.index.candidates(head, r)) for r in relations], self.model.entity.detach(),
                         self.graph.entities)

    def fold_in(self, triples: list[Triple]) -> FoldedIn:
        """Place the entities in `triples` the model does not know, against the frozen model.

        Rows are solved in closed form from the HAKE relation algebra over the description triples; a new
        task instance then takes on the mean residual of its trained siblings (the task class's other
        instances, the object's other tasks). No gradient steps: refining by the training loss from there
        measured worse on the §4.3 suite and on the held-out dev set (`irmkg bench foldin`). No existing
        parameter changes."""
        return FoldedIn.fit(self, triples)


class FoldedIn:
    """A frozen model plus embeddings for a handful of new entities; answers like a `Predictor`."""

    def __init__(self, base: Predictor, names: list[str], types: list[str], rows: Tensor, triples: Tensor, seconds: float) -> None:
        self.base, self.new_names, self.new_types, self.rows, self.seconds = base, names, types, rows, seconds
        self.n_known = base.graph.num_entities
        self.name_id = {n: self.n_known + i for i, n in enumerate(names)}
        self.extra = CandidateIndex(base.graph, triples)
        by_type: dict[str, list[int]] = defaultdict(list)
        for i, t in enumerate(types):
            by_type[t].append(self.n_known + i)
        self.extra.range_pool = [torch.tensor(by_type.get(base.graph.schema.relations[r].range, []), dtype=torch.long)
                                 for r in base.graph.relations]

    def entity_id(self, name: str) -> int:
        return self.name_id[name] if name in self.name_id else self.base.graph.entity_id[name]

    def predict(self, task_instance: str, relations: Iterable[str]) -> dict[str, Ranked]:
        head = self.entity_id(task_instance)
        entity = torch.cat([self.base.model.entity.detach(), self.rows])
        names = self.base.graph.entities + self.new_names
        return self.base.rank(head, [(r, self.base.index.candidates(head, r, extra=self.extra)) for r in relations],
                              entity, names)

    # New entities of these types also take on their trained siblings' residuals (what training put into a
    # task instance beyond its description: its parameters). For objects and components it measured no
    # better and costs ~30 ms.
    RESIDUAL_TYPES = ("Task_Instance",)

    @classmethod
    def fit(cls, base: Predictor, triples: list[Triple]) -> FoldedIn:
        t0 = time.perf_counter()
        graph = base.graph
        schema = graph.schema
        names: list[str] = []
        types: list[str] = []
        for h, r, t in triples:
            rel = schema.relations[r]
            for n, ty in ((h, rel.domain), (t, rel.range)):
                if n not in graph.entity_id and n not in names:
                    names.append(n)
                    types.append(ty)
        n_known = graph.num_entities
        local = {n: n_known + i for i, n in enumerate(names)}
        eid = lambda n: local.get(n, graph.entity_id.get(n, -1))  # noqa: E731
        rows = torch.tensor([(eid(h), graph.relation_id[r], eid(t)) for h, r, t in triples], dtype=torch.long).reshape(-1, 3)
        new = cls._initial_rows(base, names, types, rows)
        return cls(base, names, types, new, rows, time.perf_counter() - t0)

    @staticmethod
    def _estimate(model: HakeModel, items: list[tuple[int, bool, Tensor]], fallback_modulus: Tensor) -> Tensor | None:
        """The closed-form row of an entity from triples whose other side is placed. `items`: (relation id,
        the entity is the head, the other side's row). Each triple gives a phase estimate (h_p + r_p = t_p,
        Eq. 4 at distance 0) and a linear modulus constraint h_m (r_m + r_b) = t_m (1 − r_b) (the mixture-bias
        form of `functional.hake_distance_parts`; r_b = 0 without bias). Phases are averaged on the circle,
        moduli solved by least squares per dimension."""
        if not items:
            return None
        c = model.config
        d = c.dim
        scale = math.pi / c.embedding_range
        rel = model.relation.detach()
        rid = torch.tensor([r for r, _, _ in items])
        head = torch.tensor([is_head for _, is_head, _ in items])[:, None]
        other = torch.stack([e for _, _, e in items])
        r_p, r_m, r_b = rel[rid, :d], rel[rid, d:2 * d].abs(), rel[rid, 2 * d:]
        r_b = torch.maximum(r_b.clamp(max=1.0), -r_m) if c.use_bias else torch.zeros_like(r_b)
        o_p, o_m = other[:, :d], other[:, d:]
        phase = torch.where(head, o_p - r_p, o_p + r_p) * scale
        a = torch.where(head, r_m + r_b, 1 - r_b)
        b = torch.where(head, o_m * (1 - r_b), o_m * (r_m + r_b))
        phase = torch.atan2(torch.sin(phase).sum(0), torch.cos(phase).sum(0)) / scale
        num, den = (a * b).sum(0), (a * a).sum(0)
        modulus = torch.where(den > 1e-6, num / den.clamp(min=1e-6), fallback_modulus)
        return torch.cat([phase, modulus])

    @classmethod
    def _initial_rows(cls, base: Predictor, names: list[str], types: list[str], rows: Tensor) -> Tensor:
        """Closed-form rows (`_estimate`) in two sweeps: first in order of reachability from the known graph,
        then again with every neighbour placed (a task on a new object sees the object's row). New task
        instances then add the mean residual of their known siblings — trained row minus the sibling's own
        closed form from the same kinds of triples — taken relative to the new row, so phases need no
        unwrapping. An entity no triple connects to a placed one keeps the mean of its type."""
        model, graph = base.model, base.graph
        frozen = model.entity.detach()
        n_known, d = frozen.shape[0], model.config.dim
        period = 2 * model.config.embedding_range  # of a phase in stored units
        wrap = lambda x: torch.remainder(x + period / 2, period) - period / 2  # noqa: E731
        out = torch.empty(len(names), frozen.shape[1])
        for i, ty in enumerate(types):
            pool = graph.ids_of_type(ty)
            out[i] = frozen[pool].mean(dim=0) if len(pool) else frozen.mean(dim=0)
        fallback = out.clone()
        row_list = rows.tolist()
        placed: set[int] = set()

        def items_of(gid: int) -> list[tuple[int, bool, Tensor]]:
            items = []
            for h, r, t in row_list:
                if gid not in (h, t) or h == t:
                    continue
                other = t if h == gid else h
                if other >= n_known and other - n_known not in placed:
                    continue
                items.append((r, h == gid, frozen[other] if other < n_known else out[other - n_known]))
            return items

        for _ in range(len(names)):
            grew = False
            for j in range(len(names)):
                if j not in placed and (e := cls._estimate(model, items_of(n_known + j), fallback[j, d:])) is not None:
                    out[j] = e
                    placed.add(j)
                    grew = True
            if not grew:
                break
        for j in sorted(placed):
            out[j] = cls._estimate(model, items_of(n_known + j), fallback[j, d:])

        idx = base.index
        for j, ty in enumerate(types):
            if ty not in cls.RESIDUAL_TYPES or j not in placed:
                continue
            gid = n_known + j
            roles = [(r, h == gid, t if h == gid else h) for h, r, t in row_list if gid in (h, t) and h != t]
            kinds = {(r, is_head) for r, is_head, _ in roles}
            siblings: dict[int, None] = {}
            for r, is_head, other in roles:
                if other < n_known:
                    siblings.update(dict.fromkeys(idx.inc.get((other, r), []) if is_head else idx.out.get((other, r), [])))
            deltas = []
            for s in siblings:
                items = [(r, is_head, frozen[x]) for r, is_head in kinds
                         for x in (idx.out.get((s, r), []) if is_head else idx.inc.get((s, r), []))]
                e = cls._estimate(model, items, frozen[s, d:])
                if e is not None:
                    delta = frozen[s] - e
                    delta[:d] = wrap(delta[:d])
                    deltas.append(delta)
            if deltas:
                out[j] = out[j] + torch.stack(deltas).mean(dim=0)
        return out
