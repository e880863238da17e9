"""The HAKE model's parameters (entity and relation embeddings, learned phase and modulus weights).

The scoring math lives in `app.kge.functional`; this module only owns the tensors and their growth when a
learning session brings new entities or relations.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from app.kge.functional import hake_score
from app.kge.hyper import HakeConfig


class HakeModel(nn.Module):
    def __init__(self, config: HakeConfig, num_entities: int, num_relations: int, *, generator: torch.Generator) -> None:
        super().__init__()
        self.config = config
        self.entity = nn.Parameter(self._new_entities(num_entities, generator))
        self.relation = nn.Parameter(self._new_relations(num_relations, generator))
        self.phase_weight = nn.Parameter(torch.tensor([config.phase_weight * config.embedding_range]))
        self.modulus_weight = nn.Parameter(torch.tensor([config.modulus_weight]))

    def _new_entities(self, n: int, generator: torch.Generator) -> Tensor:
        rng = self.config.embedding_range
        return (torch.rand(n, 2 * self.config.dim, generator=generator) * 2 - 1) * rng

    def _new_relations(self, n: int, generator: torch.Generator) -> Tensor:
        d, rng = self.config.dim, self.config.embedding_range
        rows = (torch.rand(n, 3 * d, generator=generator) * 2 - 1) * rng
        rows[:, d : 2 * d] = 1.0  # modulus starts as the identity scaling
        rows[:, 2 * d :] = 0.0  # bias starts at zero
        return rows

    def grow(self, num_entities: int, num_relations: int, *, generator: torch.Generator) -> tuple[int, int]:
        """Append rows for new entities / relations (initialised like fresh ones); returns how many."""
        add_e = num_entities - self.entity.shape[0]
        add_r = num_relations - self.relation.shape[0]
        if add_e < 0 or add_r < 0:
            raise ValueError("a model never shrinks")
        with torch.no_grad():
            if add_e:
                self.entity = nn.Parameter(torch.cat([self.entity.data, self._new_entities(add_e, generator)]))
            if add_r:
                self.relation = nn.Parameter(torch.cat([self.relation.data, self._new_relations(add_r, generator)]))
        return add_e, add_r

    def score(self, h: Tensor, r: Tensor, t: Tensor) -> Tensor:
        """Scores of id tensors broadcast as `h: (B, n|1)`, `r: (B, 1)`, `t: (B, n|1)` → `(B, n)`."""
        # F.embedding's backward is a dense index_add, ~3× faster on CPU than advanced indexing's.
        return self.score_embeddings(F.embedding(h, self.entity), F.embedding(r, self.relation), F.embedding(t, self.entity))

    def score_embeddings(self, h: Tensor, r: Tensor, t: Tensor) -> Tensor:
        c = self.config
        return hake_score(
            h, r, t, gamma=c.gamma, phase_weight=self.phase_weight, modulus_weight=self.modulus_weight,
            embedding_range=c.embedding_range, use_bias=c.use_bias,
        )
