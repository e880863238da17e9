"""Ranking the candidates of a parameter relation, for known task instances and — through fold-in — for
objects and tasks the model has never seen."""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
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

    def fold_in(self, triples: list[Triple], *, steps: int = 20, lr: float = 0.02, negatives: int = 32, seed: int = 0) -> FoldedIn:
        """Fit embeddings for the entities in `triples` the model does not know, against the frozen model.

        New rows start at the mean of their nearest known relatives (entities sharing a neighbour through
        the same relation, else entities of the same type) and are refined by the same self-adversarial
        loss; no existing parameter changes."""
        return FoldedIn.fit(self, triples, steps=steps, lr=lr, negatives=negatives, seed=seed)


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

    @classmethod
    def fit(cls, base: Predictor, triples: list[Triple], *, steps: int, lr: float, negatives: int, seed: int) -> FoldedIn:
        t0 = time.perf_counter()
        graph, model = base.graph, base.model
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
        frozen = model.entity.detach()
        new = torch.nn.Parameter(cls._initial_rows(base, names, types, triples, local))
        if names:
            cls._refine(model, frozen, new, rows, base, steps, lr, negatives, seed)
        return cls(base, names, types, new.detach(), rows, time.perf_counter() - t0)

    @staticmethod
    def _initial_rows(base: Predictor, names, types, triples, local) -> Tensor:
        graph, frozen = base.graph, base.model.entity.detach()
        idx = base.index
        relatives: dict[str, list[int]] = defaultdict(list)
        for h, r, t in triples:
            rid = graph.relation_id[r]
            if h in local and t in graph.entity_id:  # siblings: known heads with the same tail
                relatives[h] += idx.inc.get((graph.entity_id[t], rid), [])
            if t in local and h in graph.entity_id:  # known tails of the same head
                relatives[t] += idx.out.get((graph.entity_id[h], rid), [])
        out = torch.empty(len(names), frozen.shape[1])
        for i, (n, ty) in enumerate(zip(names, types)):
            pool = relatives.get(n) or graph.ids_of_type(ty).tolist() or list(range(len(graph.entities)))
            out[i] = frozen[torch.tensor(pool)].mean(dim=0)
        return out

    @staticmethod
    def _refine(model, frozen, new, rows, base, steps, lr, negatives, seed) -> None:
        """A few Adam steps on the new rows only, over a small local table of the rows involved."""
        gen = torch.Generator().manual_seed(seed)
        n_known = frozen.shape[0]
        heads, tails = base.graph.type_pools()
        rel = rows[:, 1]
        # Corrupt only the new side of each triple: the known side is already placed by the model.
        corrupt_tail = rows[:, 2] >= n_known
        pools = [tails[r] if ct else heads[r] for r, ct in zip(rel.tolist(), corrupt_tail.tolist())]
        neg = torch.stack([p[torch.randint(len(p), (steps, negatives), generator=gen)] if len(p) else
                           torch.zeros(steps, negatives, dtype=torch.long) for p in pools], dim=1)  # (steps, n, k)
        valid = torch.tensor([len(p) > 1 for p in pools])[None, :, None] & (
            neg != torch.where(corrupt_tail, rows[:, 2], rows[:, 0])[None, :, None])
        # Local ids: the known rows that occur (positives' known sides, all negatives), then the new rows.
        known_ids = torch.unique(torch.cat([rows[:, 0][rows[:, 0] < n_known], rows[:, 2][rows[:, 2] < n_known], neg.flatten()]))
        local = torch.full((n_known,), -1, dtype=torch.long)
        local[known_ids] = torch.arange(len(known_ids))
        to_local = lambda ids: torch.where(ids < n_known, local[ids.clamp(max=n_known - 1)], ids - n_known + len(known_ids))  # noqa: E731
        h_loc, t_loc, neg_loc = to_local(rows[:, 0:1]), to_local(rows[:, 2:3]), to_local(neg)
        frozen_sub = frozen[known_ids]
        r_emb = model.relation.detach()[rel][:, None]
        opt = torch.optim.Adam([new], lr=lr)
        for step in range(steps):
            table = torch.cat([frozen_sub, new])
            h, t, negs = table[h_loc], table[t_loc], table[neg_loc[step]]
            pos = model.score_embeddings(h, r_emb, t).squeeze(1)
            neg_score = torch.where(corrupt_tail[:, None], model.score_embeddings(h, r_emb, negs),
                                    model.score_embeddings(negs, r_emb, t))
            ok = valid[step]
            p = torch.nan_to_num(torch.softmax(neg_score.masked_fill(~ok, float("-inf")), dim=1), nan=0.0).detach()
            loss = -(F.logsigmoid(pos).mean() + (p * F.logsigmoid(-neg_score)).sum(dim=1).mean()) / 2
            opt.zero_grad()
            loss.backward()
            opt.step()
