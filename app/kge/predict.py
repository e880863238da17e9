"""Ranking the candidates of a parameter relation for a task instance."""

from __future__ import annotations

from collections import defaultdict

import torch
from torch import Tensor

from app.kge.graph import IndexedGraph
from app.kge.model import HakeModel


class CandidateIndex:
    """Candidates per (head, parameter relation): the relation's range type, narrowed by `candidates_via`
    (e.g. Which_Component: only the components of the task's object instance)."""

    def __init__(self, graph: IndexedGraph, triples: Tensor) -> None:
        self.graph = graph
        self.out: dict[tuple[int, int], list[int]] = defaultdict(list)
        self.inc: dict[tuple[int, int], list[int]] = defaultdict(list)
        for h, r, t in triples.tolist():
            self.out[(h, r)].append(t)
            self.inc[(t, r)].append(h)
        _, tails = graph.type_pools()
        self.range_pool = tails

    def candidates(self, head: int, relation: str) -> list[int]:
        rel = self.graph.schema.relations[relation]
        rid = self.graph.relation_id[relation]
        if not rel.candidates_via:
            return self.range_pool[rid].tolist()
        frontier = {head}
        for step in rel.candidates_via:
            sid = self.graph.relation_id[step.relation]
            table = self.inc if step.inverse else self.out
            frontier = {n for f in frontier for n in table.get((f, sid), [])}
        allowed = set(self.range_pool[rid].tolist())
        return sorted(frontier & allowed)


@torch.no_grad()
def rank(model: HakeModel, head: int, relation_id: int, candidates: list[int]) -> tuple[list[int], Tensor]:
    """Candidates best first, with their scores."""
    if not candidates:
        return [], torch.empty(0)
    cand = torch.tensor(candidates, dtype=torch.long)
    scores = model.score(torch.tensor([[head]]), torch.tensor([[relation_id]]), cand[None, :]).squeeze(0)
    order = torch.argsort(scores, descending=True)
    return cand[order].tolist(), scores[order]
