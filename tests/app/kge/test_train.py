"""The trainer's negatives: typed, and filtered against the triples known to be true."""

from __future__ import annotations

import torch

from app.kge.graph import IndexedGraph
from app.kge.train import NegativeSampler


def test_a_negative_is_kept_exactly_when_it_is_not_a_known_triple(schema, toy):
    graph = IndexedGraph.build(schema, toy)
    known = graph.index(toy)
    sampler = NegativeSampler(graph, known)
    truth = {tuple(x) for x in known.tolist()}
    gen = torch.Generator().manual_seed(0)
    kept = dropped = 0
    for mode in ("tail", "head"):
        for _ in range(20):
            batch = known[torch.randint(len(known), (32,), generator=gen)]
            neg, valid = sampler.sample(batch, mode, 8, gen)
            for (h, r, t), row, ok in zip(batch.tolist(), neg.tolist(), valid.tolist()):
                pool = sampler.pools[mode][1][r].item()
                for e, v in zip(row, ok):
                    triple = (h, r, e) if mode == "tail" else (e, r, t)
                    assert v == (triple not in truth and pool > 1), (mode, triple)
                    kept, dropped = kept + v, dropped + (not v)
    assert kept > 0 and dropped > 0
