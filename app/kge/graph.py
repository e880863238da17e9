"""A knowledge graph indexed for embedding: entity and relation ids, entity types, typed candidate pools.

Built from triples plus the schema (entity types follow from each relation's domain and range), so the
trainer, the benchmarks and the service share one indexing.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import torch

from app.kg.schema import GraphSchema

Triple = tuple[str, str, str]


@dataclass
class IndexedGraph:
    schema: GraphSchema
    entities: list[str] = field(default_factory=list)
    entity_types: list[str] = field(default_factory=list)
    relations: list[str] = field(default_factory=list)
    entity_id: dict[str, int] = field(default_factory=dict)
    relation_id: dict[str, int] = field(default_factory=dict)

    @classmethod
    def build(cls, schema: GraphSchema, triples: Iterable[Triple], *, entity_order: Sequence[str] = ()) -> IndexedGraph:
        g = cls(schema, relations=list(schema.relations))
        g.relation_id = {r: i for i, r in enumerate(g.relations)}
        for name in entity_order:
            g._ensure(name, None)
        g.add_triples(triples)
        return g

    def _ensure(self, name: str, type_name: str | None) -> int:
        idx = self.entity_id.get(name)
        if idx is None:
            idx = len(self.entities)
            self.entities.append(name)
            self.entity_types.append(type_name or "")
            self.entity_id[name] = idx
        elif type_name and not self.entity_types[idx]:
            self.entity_types[idx] = type_name
        return idx

    def add_triples(self, triples: Iterable[Triple]) -> torch.Tensor:
        """Index the triples (adding unknown entities at the end) and return them as an (n, 3) id tensor."""
        rows = []
        for h, r, t in triples:
            rel = self.schema.relations[r]
            rows.append((self._ensure(h, rel.domain), self.relation_id[r], self._ensure(t, rel.range)))
        return torch.tensor(rows, dtype=torch.long).reshape(-1, 3)

    def index(self, triples: Iterable[Triple]) -> torch.Tensor:
        """Ids of triples whose entities are all known (KeyError otherwise)."""
        rows = [(self.entity_id[h], self.relation_id[r], self.entity_id[t]) for h, r, t in triples]
        return torch.tensor(rows, dtype=torch.long).reshape(-1, 3)

    @property
    def num_entities(self) -> int:
        return len(self.entities)

    def ids_of_type(self, type_name: str) -> torch.Tensor:
        return torch.tensor([i for i, t in enumerate(self.entity_types) if t == type_name], dtype=torch.long)

    def type_pools(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Per relation id: the entity ids of its domain type and of its range type (cached until the
        graph grows; fold-in asks for them on every query)."""
        cached = self.__dict__.get("_pools")
        if cached is not None and cached[0] == len(self.entities):
            return cached[1]
        pools = self._type_pools()
        self.__dict__["_pools"] = (len(self.entities), pools)
        return pools

    def _type_pools(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        by_type: dict[str, list[int]] = {}
        for i, t in enumerate(self.entity_types):
            by_type.setdefault(t, []).append(i)
        heads = [torch.tensor(by_type.get(self.schema.relations[r].domain, []), dtype=torch.long) for r in self.relations]
        tails = [torch.tensor(by_type.get(self.schema.relations[r].range, []), dtype=torch.long) for r in self.relations]
        return heads, tails
