"""Training HAKE with self-adversarial negative sampling (paper Eq. 7), optionally under synaptic
intelligence (Eq. 8). Negatives come from the relation's domain or range type and are filtered against
the known true triples; head- and tail-corrupting batches alternate, as in official HAKE."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor

from app.errors import IrmkgError
from app.kge.graph import IndexedGraph
from app.kge.hyper import TrainConfig
from app.kge.model import HakeModel
from app.kge.predict import CandidateIndex
from app.kge.si import SIState, SynapticIntelligence


class DivergedError(IrmkgError):
    code = "training_diverged"


@dataclass
class Progress:
    step: int
    steps: int
    loss: float
    elapsed_s: float

    @property
    def eta_s(self) -> float:
        return self.elapsed_s / max(self.step, 1) * (self.steps - self.step)


@dataclass
class TrainResult:
    si_state: SIState
    loss_curve: list[tuple[int, float]] = field(default_factory=list)
    seconds: float = 0.0


class NegativeSampler:
    """Typed, filtered negatives: corrupt the tail with range-type entities, or the head with domain-type
    entities that have the relation in the graph at all (the local closed-world assumption): a task whose
    gripper is unknown is no evidence against any gripper, so it never serves as a negative head."""

    def __init__(self, graph: IndexedGraph, known: Tensor) -> None:
        _, tails = graph.type_pools()
        heads = [torch.unique(known[known[:, 1] == r, 0]) for r in range(len(graph.relations))]
        self.n_e, self.n_r = graph.num_entities, len(graph.relations)
        self.pools = {"head": self._pad(heads), "tail": self._pad(tails)}
        self.known = torch.unique(self._key(known[:, 0], known[:, 1], known[:, 2]))

    @staticmethod
    def _pad(pools: list[Tensor]) -> tuple[Tensor, Tensor]:
        width = max((len(p) for p in pools), default=1) or 1
        table = torch.zeros(len(pools), width, dtype=torch.long)
        for i, p in enumerate(pools):
            if len(p):
                table[i, : len(p)] = p
        return table, torch.tensor([len(p) for p in pools], dtype=torch.long)

    def _key(self, h: Tensor, r: Tensor, t: Tensor) -> Tensor:
        return (h * self.n_r + r) * self.n_e + t

    def _known_key(self, keys: Tensor) -> Tensor:
        """Whether each key is a known true triple's: a binary search in the sorted keys (`torch.isin` sorts
        the known keys again on every call, which grows with the graph)."""
        if len(self.known) == 0:
            return torch.zeros_like(keys, dtype=torch.bool)
        at = torch.searchsorted(self.known, keys).clamp_(max=len(self.known) - 1)
        return self.known[at] == keys

    def set_candidates(self, table: Tensor, sizes: Tensor) -> None:
        """Per training triple, the tails a prediction ranks (e.g. the components of the task's object).

        Half of a tail batch's negatives for such triples come from there: those are the answers the
        model must tell apart at query time."""
        self.cand_table, self.cand_sizes = table, sizes

    def sample(
        self, batch: Tensor, mode: str, k: int, generator: torch.Generator, rows: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """(negative entity ids (B, k), mask (B, k): True where the corrupted triple is not known to be true)."""
        table, sizes = self.pools[mode]
        rel = batch[:, 1]
        size = sizes[rel].clamp(min=1)
        pick = (torch.rand(len(batch), k, generator=generator) * size[:, None]).long()
        neg = table[rel[:, None], pick]
        if mode == "tail" and rows is not None and getattr(self, "cand_table", None) is not None:
            csize = self.cand_sizes[rows]
            half = k // 2
            cpick = (torch.rand(len(batch), half, generator=generator) * csize.clamp(min=1)[:, None]).long()
            hard = self.cand_table[rows[:, None], cpick]
            neg[:, :half] = torch.where((csize > 1)[:, None], hard, neg[:, :half])
        if mode == "tail":
            keys = self._key(batch[:, 0:1], rel[:, None], neg)
        else:
            keys = self._key(neg, rel[:, None], batch[:, 2:3])
        valid = ~self._known_key(keys) & (sizes[rel] > 1)[:, None]
        return neg, valid


def candidate_table(graph: IndexedGraph, triples: Tensor, known: Tensor) -> tuple[Tensor, Tensor]:
    """Padded per-triple candidate tails for relations with `candidates_via` (size 0 elsewhere)."""
    index = CandidateIndex(graph, known)
    restricted = {graph.relation_id[r.name]: r.name for r in graph.schema.relations.values() if r.candidates_via}
    lists = [index.candidates(h, restricted[r]) if r in restricted else [] for h, r, _ in triples.tolist()]
    width = max((len(c) for c in lists), default=1) or 1
    table = torch.zeros(len(lists), width, dtype=torch.long)
    for i, c in enumerate(lists):
        table[i, : len(c)] = torch.tensor(c, dtype=torch.long) if c else 0
    return table, torch.tensor([len(c) for c in lists], dtype=torch.long)


def subsampling_weights(triples: Tensor, start: int) -> Tensor:
    """√(1 / (freq(h, r) + freq(t, r⁻¹))) with counts starting at `start` (official HAKE)."""
    hr = triples[:, 0] * 1_000_003 + triples[:, 1]
    tr = triples[:, 2] * 1_000_003 + triples[:, 1]
    _, hr_inv, hr_cnt = torch.unique(hr, return_inverse=True, return_counts=True)
    _, tr_inv, tr_cnt = torch.unique(tr, return_inverse=True, return_counts=True)
    freq = (hr_cnt[hr_inv] + start) + (tr_cnt[tr_inv] + start)
    return torch.sqrt(1.0 / freq.float())


def adversarial_loss(pos: Tensor, neg: Tensor, valid: Tensor, weight: Tensor, temperature: float) -> Tensor:
    """Eq. 7: −log σ(s⁺) − Σ softmax(α s⁻)·log σ(−s⁻), each weighted by subsampling weight, averaged / 2."""
    neg_logits = (neg * temperature).masked_fill(~valid, float("-inf"))
    p = torch.nan_to_num(torch.softmax(neg_logits, dim=1), nan=0.0).detach()
    neg_term = (p * F.logsigmoid(-neg)).sum(dim=1)
    pos_term = F.logsigmoid(pos)
    w = weight / weight.sum()
    return -((w * pos_term).sum() + (w * neg_term).sum()) / 2


def train(
    model: HakeModel,
    graph: IndexedGraph,
    triples: Tensor,
    config: TrainConfig,
    *,
    known: Tensor | None = None,
    si_prior: SIState | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> TrainResult:
    """Train `model` on `triples` ((n, 3) ids). `known` (default: the triples) filters false negatives.

    With `si_prior` the SI penalty of earlier sessions applies (λ = config.si_strength).
    Raises `DivergedError` on a NaN/Inf loss; the caller's model state is then not to be used."""
    if len(triples) == 0:
        raise IrmkgError("no triples to train on")
    gen = torch.Generator().manual_seed(config.seed)
    sampler = NegativeSampler(graph, triples if known is None else known)
    sampler.set_candidates(*candidate_table(graph, triples, triples if known is None else known))
    weights = subsampling_weights(triples, config.subsampling_start)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(config.steps // 2, 1), gamma=0.1)
    si = SynapticIntelligence(model, si_prior, strength=config.si_strength, xi=config.si_xi)
    result = TrainResult(si_state=SIState())
    t0 = time.perf_counter()
    report_every = max(config.steps // 100, 1)
    for step in range(1, config.steps + 1):
        idx = torch.randint(len(triples), (min(config.batch_size, len(triples)),), generator=gen)
        batch, w = triples[idx], weights[idx]
        mode = "tail" if step % 2 else "head"
        neg, valid = sampler.sample(batch, mode, config.negatives, gen, idx)
        h, r, t = batch[:, 0:1], batch[:, 1:2], batch[:, 2:3]
        pos = model.score(h, r, t).squeeze(1)
        negs = model.score(h, r, neg) if mode == "tail" else model.score(neg, r, t)
        loss = adversarial_loss(pos, negs, valid, w, config.adversarial_temperature)
        if not torch.isfinite(loss):
            raise DivergedError(f"training diverged at step {step}: loss {loss.item()}")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        report = step % report_every == 0 or step == config.steps
        touched = torch.unique(torch.cat([h.flatten(), t.flatten(), neg.flatten()]))
        penalty = si.add_penalty_gradient({"entity": touched}, value=report)
        opt.step()
        sched.step()
        si.after_step()
        if report:
            value = loss.item() + float(penalty)
            if not math.isfinite(value):
                raise DivergedError(f"training diverged at step {step}: loss {value}")
            result.loss_curve.append((step, value))
            if progress:
                progress(Progress(step, config.steps, value, time.perf_counter() - t0))
    result.si_state = si.finish()
    result.seconds = time.perf_counter() - t0
    return result
