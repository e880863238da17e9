"""The training state that survives a session, saved and loaded as one unit: entity and relation index,
embeddings, SI importance, hyper-parameters, the training graph's hash and metrics."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import torch

from app.errors import IrmkgError
from app.kg.schema import GraphSchema
from app.kge.graph import IndexedGraph, Triple
from app.kge.hyper import HakeConfig, TrainConfig
from app.kge.model import HakeModel
from app.kge.si import SIState
from app.kge.train import Progress, train

FORMAT = "irmkg-sihake/1"


def graph_hash(triples: Iterable[Triple]) -> str:
    h = hashlib.sha256()
    for t in sorted(set(triples)):
        h.update("\t".join(t).encode() + b"\n")
    return h.hexdigest()


@dataclass
class ModelState:
    graph: IndexedGraph
    model: HakeModel
    si: SIState
    hake: HakeConfig
    training: TrainConfig
    triples: list[Triple]  # everything the model has been trained on, over all sessions
    graph_sha256: str
    metrics: dict = field(default_factory=dict)
    loss_curve: list[tuple[int, float]] = field(default_factory=list)
    sessions: int = 1

    # -- persistence -------------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        payload = {
            "format": FORMAT,
            "meta": json.dumps({
                "entities": self.graph.entities, "entity_types": self.graph.entity_types,
                "relations": self.graph.relations, "hake": self.hake.to_dict(), "training": self.training.to_dict(),
                "graph_sha256": self.graph_sha256, "metrics": self.metrics, "loss_curve": self.loss_curve,
                "sessions": self.sessions, "triples": self.triples,
            }),
            "params": {n: p.detach().clone() for n, p in self.model.named_parameters()},
            "si_omega": self.si.omega,
            "si_anchor": self.si.anchor,
        }
        buf = io.BytesIO()
        torch.save(payload, buf)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, schema: GraphSchema) -> ModelState:
        try:
            payload = torch.load(io.BytesIO(data), weights_only=True)
        except Exception as exc:  # noqa: BLE001 - any corruption is one error to the caller
            raise IrmkgError(f"model artifact is unreadable: {exc}") from None
        if payload.get("format") != FORMAT:
            raise IrmkgError(f"model artifact has format {payload.get('format')!r}, expected {FORMAT}")
        meta = json.loads(payload["meta"])
        graph = IndexedGraph(schema, list(meta["entities"]), list(meta["entity_types"]), list(meta["relations"]))
        graph.entity_id = {n: i for i, n in enumerate(graph.entities)}
        graph.relation_id = {n: i for i, n in enumerate(graph.relations)}
        hake = HakeConfig(**meta["hake"])
        model = HakeModel(hake, 0, 0, generator=torch.Generator())
        for name, value in payload["params"].items():
            setattr(model, name, torch.nn.Parameter(value))
        return cls(graph, model, SIState(payload["si_omega"], payload["si_anchor"]), hake,
                   TrainConfig(**meta["training"]), [tuple(t) for t in meta["triples"]], meta["graph_sha256"],
                   meta["metrics"], [tuple(x) for x in meta["loss_curve"]], meta["sessions"])

    def save(self, path: Path) -> None:
        """Atomic: written to a temporary file in the same folder, then renamed over `path`."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(self.to_bytes())
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: Path, schema: GraphSchema) -> ModelState:
        return cls.from_bytes(Path(path).read_bytes(), schema)


def train_initial(
    schema: GraphSchema,
    triples: list[Triple],
    hake: HakeConfig | None = None,
    training: TrainConfig | None = None,
    *,
    progress: Callable[[Progress], None] | None = None,
    entity_order: Iterable[str] = (),
) -> ModelState:
    """The first session: a fresh model trained on the whole graph (no SI penalty yet)."""
    hake, training = hake or HakeConfig(), training or TrainConfig()
    graph = IndexedGraph.build(schema, triples, entity_order=entity_order)
    ids = graph.index(triples)
    torch.manual_seed(training.seed)
    model = HakeModel(hake, graph.num_entities, len(graph.relations), generator=torch.Generator().manual_seed(training.seed))
    result = train(model, graph, ids, training, progress=progress)
    return ModelState(graph, model, result.si_state, hake, training, list(triples), graph_hash(triples),
                      loss_curve=result.loss_curve)


def continue_session(
    state: ModelState,
    new_triples: list[Triple],
    training: TrainConfig | None = None,
    *,
    removed: list[Triple] = (),
    progress: Callable[[Progress], None] | None = None,
) -> ModelState:
    """A continual session: the previous model, grown for new entities, trained on the new triples only,
    with the SI penalty of the earlier sessions (λ = training.si_strength; 0 gives plain HAKE).
    `removed`: triples of the previous model that no longer hold (a parameter an upload replaced): they
    leave the new state's triples, so neither prediction nor the negatives' filter takes them as true.
    The previous state is not modified."""
    training = training or state.training
    previous = ModelState.from_bytes(state.to_bytes(), state.graph.schema)  # a private copy
    graph, model = previous.graph, previous.model
    ids = graph.add_triples(new_triples)
    model.grow(graph.num_entities, len(graph.relations), generator=torch.Generator().manual_seed(training.seed + state.sessions))
    gone = set(removed)
    all_triples = list(dict.fromkeys([x for x in previous.triples if x not in gone] + list(new_triples)))
    known = graph.index(all_triples)
    result = train(model, graph, ids, training, known=known, si_prior=previous.si, progress=progress)
    return ModelState(graph, model, result.si_state, previous.hake, training, all_triples, graph_hash(all_triples),
                      loss_curve=result.loss_curve, sessions=state.sessions + 1)
