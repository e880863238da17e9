"""The active model inside an API process, swapped without downtime when another version is activated.

Requests read `current()`; it checks the database's active version at most every `poll_s` seconds and,
when it changed, loads the new artifact and swaps the reference. Requests in flight keep the model they
started with, and requests that arrive while another loads go on with the version in hand."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor

from app.db.engine import Database
from app.errors import IrmkgError
from app.kg.schema import GraphSchema
from app.kge.predict import Predictor
from app.kge.state import ModelState
from app.models import registry


class NoActiveModel(IrmkgError):
    """Asked for model answers before any model version was activated (the first one still trains)."""

    code = "no_active_model"

    def __init__(self) -> None:
        super().__init__("no model version is active yet; the first one is still training")


@dataclass(frozen=True)
class Facts:
    """Lookups over the triples a model was trained on, built once per loaded version."""

    labelled: dict[str, dict[str, str]]  # task instance → {"gripper", "force", "component"}
    categories: dict[str, str]  # component class → its category
    components: dict[tuple[str, str, str], str]  # (object class, category, material) → a component class

    @classmethod
    def of(cls, triples: list[tuple[str, str, str]]) -> Facts:
        keys = {"Which_Gripper": "gripper", "Which_Force": "force", "Which_Component": "component"}
        found: dict[str, dict[str, str]] = {}
        cls_of, cat, mat = {}, {}, {}
        for h, r, t in triples:
            if r in keys:
                found.setdefault(h, {})[keys[r]] = t
            elif r == "Instantiate_Object":
                cls_of[t] = h
            elif r == "Specify_Component":
                cat[t] = h
            elif r == "Make":
                mat[t] = h
        components: dict[tuple[str, str, str], str] = {}
        for h, r, t in triples:
            if r == "Is_Component_Of" and t in cls_of:
                components.setdefault((cls_of[t], cat.get(h, ""), mat.get(h, "")), h)
        return cls({k: v for k, v in found.items() if len(v) == 3}, cat, components)


class SimilarTasks:
    """Cosine similarity of a task embedding to every labelled task instance of a version, for the evidence
    an answer cites: the labelled rows are normalised once per loaded version, so a query is one product."""

    def __init__(self, state: ModelState, facts: Facts) -> None:
        ids = state.graph.entity_id
        self.names = list(facts.labelled)
        self.rows = {ids[n]: i for i, n in enumerate(self.names)}
        entity = state.model.entity.detach()
        self.unit = F.normalize(entity[torch.tensor([ids[n] for n in self.names], dtype=torch.long)], dim=1)

    def top(self, query: Tensor, k: int, *, exclude: int | None = None) -> list[tuple[str, float]]:
        """The `k` most similar labelled task instances, leaving out the entity id `exclude` (the query's own)."""
        sims = self.unit @ F.normalize(query, dim=0)
        if exclude in self.rows:
            sims[self.rows[exclude]] = float("-inf")
        top = torch.topk(sims, min(k, len(self.names) - (exclude in self.rows)))
        return [(self.names[i], float(s)) for s, i in zip(top.values.tolist(), top.indices.tolist())]


@dataclass(frozen=True)
class Loaded:
    version: int
    state: ModelState
    predictor: Predictor
    facts: Facts
    similar: SimilarTasks
    # Rendered answers (JSON bytes) for known task instances, filled on first request. Bounded by the task
    # instances this version knows; it goes when the version is swapped out.
    answers: dict[str, bytes] = field(default_factory=dict, compare=False, repr=False)


class ActiveModel:
    def __init__(self, db: Database, schema: GraphSchema, *, poll_s: float = 1.0) -> None:
        self.db, self.schema, self.poll_s = db, schema, poll_s
        self._loaded: Loaded | None = None
        self._checked = 0.0
        self._lock = threading.Lock()

    @property
    def loaded(self) -> Loaded | None:
        """The version in hand, without asking the database."""
        return self._loaded

    def due(self) -> bool:
        """Whether `current()` would ask the database for the active version."""
        return time.monotonic() - self._checked >= self.poll_s

    def current(self) -> Loaded | None:
        """The active version: asks the database when due, and loads a new version then (blocking I/O and
        seconds of work on a large graph, so not to be called on the event loop while due)."""
        if self.due():
            self.refresh(wait=self._loaded is None)
        return self._loaded

    def refresh(self, *, wait: bool = True) -> Loaded | None:
        """Load the active version if it is not the one in hand. One loader at a time: with `wait=False` a
        request that finds another one loading goes on with the version in hand rather than waiting for it
        (loading takes seconds on a large graph)."""
        if not self._lock.acquire(blocking=wait):
            return self._loaded
        try:
            self._checked = time.monotonic()
            version = registry.active_version(self.db)
            if version is None or (self._loaded is not None and self._loaded.version == version):
                return self._loaded
            state = registry.load(self.db, version, self.schema)
            facts = Facts.of(state.triples)
            predictor = Predictor(state.graph, state.model, state.triples)
            predictor.warm()  # here, before the version serves, not in its first request
            self._loaded = Loaded(version, state, predictor, facts, SimilarTasks(state, facts))
            return self._loaded
        finally:
            self._lock.release()
