"""Peer KGE models from PyKEEN (TransE, RotatE, DistMult, ComplEx), trained on the same folds and asked
the same questions as SI-HAKE: rank the parameter relation's candidates for a task instance.

Optional: `pip install -e '.[bench]'`. Each model gets PyKEEN's stochastic local-closed-world training
with its default negative sampler and loss, Adam, and the same candidate sets as SI-HAKE."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from app.kg import views
from app.kg.schema import GraphSchema
from app.kg.semantics import Parameters
from app.kge.graph import IndexedGraph
from app.kge.predict import CandidateIndex

PEERS = ("TransE", "RotatE", "DistMult", "ComplEx")


def available() -> bool:
    try:
        import pykeen.models  # noqa: F401
    except ImportError:
        return False
    return True


def peer_runner(schema: GraphSchema, model_name: str, *, dim: int = 100, epochs: int = 60, lr: float = 0.02,
                seed: int = 0) -> Callable:
    from pykeen.models import model_resolver
    from pykeen.training import SLCWATrainingLoop
    from pykeen.triples import TriplesFactory

    def run(train_triples, specs, labels, test):
        tf = TriplesFactory.from_labeled_triples(np.array(train_triples, dtype=str))
        model = model_resolver.make(model_name, triples_factory=tf, embedding_dim=dim, random_seed=seed)
        loop = SLCWATrainingLoop(model=model, triples_factory=tf, optimizer=torch.optim.Adam(model.parameters(), lr=lr))
        loop.train(triples_factory=tf, num_epochs=epochs, batch_size=4096, use_tqdm=False, use_tqdm_batch=False)
        graph = IndexedGraph.build(schema, train_triples)
        index = CandidateIndex(graph, graph.index(train_triples))
        out = {}
        model.eval()
        with torch.no_grad():
            for task in sorted(test):
                answer = []
                for rel in views.PARAMETER_RELATIONS:
                    cands = [graph.entities[c] for c in index.candidates(graph.entity_id[task], rel)]
                    cands = [c for c in cands if c in tf.entity_to_id]
                    if not cands:
                        answer.append("")
                        continue
                    h, r = tf.entity_to_id[task], tf.relation_to_id[rel]
                    hrt = torch.tensor([[h, r, tf.entity_to_id[c]] for c in cands])
                    answer.append(cands[int(model.score_hrt(hrt).squeeze(-1).argmax())])
                out[task] = Parameters(*answer)
        return out

    return run
