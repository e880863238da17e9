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


@torch.no_grad()
def rank_embeddings(model: HakeModel, head: Tensor, relation_id: int, tails: Tensor) -> Tensor:
    """Scores of one head embedding `(2d,)` against tail embeddings `(n, 2d)`."""
    return model.score_embeddings(head[None, None], model.relation[relation_id][None, None], tails[None]).squeeze(0)


class Predictor:
    """Answers parameter queries from a trained model; never changes it."""

    def __init__(self, graph: IndexedGraph, model: HakeModel, triples: Iterable[Triple]) -> None:
        self.graph, self.model = graph, model
        self.index = CandidateIndex(graph, graph.index(triples))

    def ranked(self, head: int, relation: str, candidates: list[int], entity: Tensor, names: list[str]) -> Ranked:
        if not candidates:
            return Ranked([], [], [])
        cand = torch.tensor(candidates, dtype=torch.long)
        scores = rank_embeddings(self.model, entity[head], self.graph.relation_id[relation], entity[cand])
        order = torch.argsort(scores, descending=True)
        probs = torch.softmax(scores, dim=0)
        return Ranked([names[candidates[i]] for i in order.tolist()], scores[order].tolist(), probs[order].tolist())

    def predict(self, task_instance: str, relations: Iterable[str]) -> dict[str, Ranked]:
        head = self.graph.entity_id[task_instance]
        entity = self.model.entity.detach()
        return {r: self.ranked(head, r, self.index.candidates(head, r), entity, self.graph.entities) for r in relations}

    def fold_in(self, triples: list[Triple], *, seed: int = 0, **options) -> FoldedIn:
        """Fit embeddings for the entities in `triples` the model does not know, against the frozen model."""
        return FoldedIn.fit(self, triples, seed=seed, **options)

    def relation_precision(self) -> tuple[Tensor, Tensor]:
        """Per relation and dimension, how tightly the trained triples satisfy it: (phase concentration
        R̄/(1 − R̄) of the residual angle h_p + r_p − t_p, inverse variance of the modulus residual
        h_m (r_m + r_b) − t_m (1 − r_b)). Relations without triples get uniform weights."""
        cached = self.__dict__.get("_relation_precision")
        if cached is not None:
            return cached
        model = self.model
        c = model.config
        d = c.dim
        scale = math.pi / c.embedding_range
        e, rel = model.entity.detach(), model.relation.detach()
        n_r = rel.shape[0]
        kp, km = torch.ones(n_r, d), torch.ones(n_r, d)
        rows = torch.tensor([(h, r, t) for (h, r), ts in self.index.out.items() for t in ts], dtype=torch.long).reshape(-1, 3)
        for r in range(n_r):
            sel = rows[rows[:, 1] == r]
            if len(sel) < 2:
                continue
            h, t = e[sel[:, 0]], e[sel[:, 2]]
            r_p, r_m, r_b = rel[r, :d], rel[r, d:2 * d].abs(), rel[r, 2 * d:]
            r_b = torch.maximum(r_b.clamp(max=1.0), -r_m) if c.use_bias else torch.zeros_like(r_b)
            delta = (h[:, :d] + r_p - t[:, :d]) * scale
            big_r = torch.sqrt(torch.cos(delta).mean(0) ** 2 + torch.sin(delta).mean(0) ** 2).clamp(max=0.999)
            kp[r] = big_r / (1 - big_r)
            res = h[:, d:] * (r_m + r_b) - t[:, d:] * (1 - r_b)
            km[r] = 1.0 / (res.square().mean(0) + 1e-4)
        self.__dict__["_relation_precision"] = (kp, km)
        return kp, km

    def relation_heads(self) -> list[Tensor]:
        """Per relation id: the known entities that are the head of at least one of its triples (the training's
        head-corruption pool, local closed world)."""
        cached = self.__dict__.get("_relation_heads")
        if cached is None:
            by_rel: dict[int, set[int]] = defaultdict(set)
            for h, r in self.index.out:
                by_rel[r].add(h)
            cached = [torch.tensor(sorted(by_rel.get(r, ())), dtype=torch.long) for r in range(len(self.graph.relations))]
            self.__dict__["_relation_heads"] = cached
        return cached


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
        return {r: self.base.ranked(head, r, self.base.index.candidates(head, r, extra=self.extra), entity, names)
                for r in relations}

    @classmethod
    def fit(cls, base: Predictor, triples: list[Triple], *, steps: int = 20, lr: float = 0.02, negatives: int = 32,
            seed: int = 0, init: str = "relatives", corrupt: str = "new", full_pool: bool = False,
            weighted: bool = False, temperature: float = 1.0, k: float = 1.0, group: bool = False, res_rel=None, beta: float = 0.0) -> FoldedIn:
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
        new = torch.nn.Parameter(cls._initial_rows(base, names, types, triples, local, init, rows, k, group, res_rel, beta))
        if names and steps > 0:
            if corrupt == "new":
                cls._refine(model, frozen, new, rows, base, steps, lr, negatives, seed)
            else:
                cls._refine_known(model, frozen, new, rows, base, steps, lr, negatives, seed, full_pool=full_pool,
                                  weighted=weighted, temperature=temperature, both=(corrupt == "both"))
        return cls(base, names, types, new.detach(), rows, time.perf_counter() - t0)

    @staticmethod
    def _relatives_rows(base: Predictor, names, types, triples, local) -> Tensor:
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
    def _estimate(model: HakeModel, items: list[tuple[int, bool, Tensor]], fallback_modulus: Tensor,
                  precision: tuple[Tensor, Tensor] | None = None) -> Tensor | None:
        """The closed-form row for an entity from triples whose other side is placed: `items` are
        (relation id, entity is the head, other side's row). Each triple gives a phase estimate
        (h_p + r_p = t_p) and a linear modulus constraint (h_m (r_m + r_b) = t_m (1 − r_b)); phases are
        averaged on the circle, moduli solved by least squares."""
        if not items:
            return None
        c = model.config
        d = c.dim
        scale = math.pi / c.embedding_range
        rel = model.relation.detach()
        rid = torch.tensor([r for r, _, _ in items])
        head = torch.tensor([hd for _, hd, _ in items])[:, None]
        o = torch.stack([e for _, _, e in items])
        r_p, r_m, r_b = rel[rid, :d], rel[rid, d:2 * d].abs(), rel[rid, 2 * d:]
        r_b = torch.maximum(r_b.clamp(max=1.0), -r_m) if c.use_bias else torch.zeros_like(r_b)
        o_p, o_m = o[:, :d], o[:, d:]
        ph = torch.where(head, o_p - r_p, o_p + r_p)
        a = torch.where(head, r_m + r_b, 1 - r_b)
        b = torch.where(head, o_m * (1 - r_b), o_m * (r_m + r_b))
        wp, wm = (precision[0][rid], precision[1][rid]) if precision is not None else (1.0, 1.0)
        phase = torch.atan2((wp * torch.sin(ph * scale)).sum(0), (wp * torch.cos(ph * scale)).sum(0)) / scale
        num, den = (wm * a * b).sum(0), (wm * a * a).sum(0)
        mod = torch.where(den > 1e-6, num / den.clamp(min=1e-6), fallback_modulus)
        return torch.cat([phase, mod])

    @classmethod
    def _algebra_rows(cls, base: Predictor, rows: Tensor, fallback: Tensor, residual: str = "", scale_k: float = 1.0,
                      group: bool = False, precision: bool = False, res_rel=None, beta: float = 0.0) -> Tensor:
        """Closed-form rows (see `_estimate`), two sweeps so that an entity whose neighbours are new too (a
        task on a new object) sees all of them. With `residual`, each new row also gets the mean of its known
        relatives' residuals (trained row − their own closed form from the same kinds of triples): what the
        training put into them beyond the description, e.g. their parameters."""
        model = base.model
        prec = base.relation_precision() if precision else None
        frozen = model.entity.detach()
        n_known, d = frozen.shape[0], model.config.dim
        period = 2 * model.config.embedding_range
        out = fallback.clone()
        placed: set[int] = set()
        n_new = fallback.shape[0]
        row_list = rows.tolist()

        def emb(i):
            return frozen[i] if i < n_known else out[i - n_known]

        def items_of(gid, require_placed=True):
            items = []
            for h, r, t in row_list:
                if gid not in (h, t) or h == t:
                    continue
                other = t if h == gid else h
                if other >= n_known and require_placed and (other - n_known) not in placed:
                    continue
                items.append((r, h == gid, emb(other)))
            return items

        for _ in range(n_new):  # sweep 1: in order of reachability from the known graph
            progress = False
            for j in range(n_new):
                if j not in placed:
                    e = cls._estimate(model, items_of(n_known + j), fallback[j, d:], prec)
                    if e is not None:
                        out[j] = e
                        placed.add(j)
                        progress = True
            if not progress:
                break
        for j in range(n_new):  # sweep 2: every neighbour placed
            e = cls._estimate(model, items_of(n_known + j), fallback[j, d:], prec)
            if e is not None:
                out[j] = e
        if not residual:
            return out
        idx = base.index
        res_out = out.clone()
        wrap = lambda x: torch.remainder(x + period / 2, period) - period / 2  # noqa: E731
        for j in range(n_new):
            gid = n_known + j
            roles = [(r, h == gid, t if h == gid else h) for h, r, t in row_list if gid in (h, t)]
            relatives: dict[int, float] = defaultdict(float)
            for r, is_head, other in roles:
                if other >= n_known or (res_rel is not None and base.graph.relations[r] not in res_rel):
                    continue
                sib = idx.inc.get((other, r), []) if is_head else idx.out.get((other, r), [])
                for s_ in sib:
                    relatives[s_] += 1.0 / len(sib) if group else 1.0
            if not relatives:
                continue
            kinds = {(r, is_head) for r, is_head, _ in roles}
            deltas, wts, dists = [], [], []
            for s_, wt in relatives.items():
                items = []
                for r, is_head in kinds:
                    nb = idx.out.get((s_, r), []) if is_head else idx.inc.get((s_, r), [])
                    items += [(r, is_head, frozen[x]) for x in nb]
                e = cls._estimate(model, items, frozen[s_, d:], prec)
                if e is None:
                    continue
                own, shift = frozen[s_] - e, out[j] - e  # the sibling's residual; the new row's offset from it
                own[:d], shift[:d] = wrap(own[:d]), wrap(shift[:d])
                deltas.append(own + (scale_k - 1) * shift)  # relative to out[j], so phases average unwrapped
                wts.append(wt)
                if beta:
                    dists.append(float(model.phase_weight.detach()) * torch.sin(shift[:d] * math.pi / period).abs().sum()
                                 + float(model.modulus_weight.detach()) * shift[d:].norm())
            total = sum(wts)
            if deltas:
                w = torch.tensor(wts)
                if beta and len(dists) > 1:
                    dd = torch.stack(dists)
                    w = w * torch.exp(-beta * dd / dd.median().clamp(min=1e-6))
                acc = (torch.stack(deltas) * w[:, None]).sum(0)
                total = float(w.sum())
            if total:
                res_out[j] = out[j] + acc / total
        return res_out

    @classmethod
    def _initial_rows(cls, base: Predictor, names, types, triples, local, init: str = "relatives", rows=None, k: float = 1.0,
                      group: bool = False, res_rel=None, beta: float = 0.0) -> Tensor:
        rel_rows = cls._relatives_rows(base, names, types, triples, local)
        if init == "relatives" or not names:
            return rel_rows
        if init in ("algebra", "algebra_p"):
            return cls._algebra_rows(base, rows, rel_rows, precision=init.endswith("_p"))
        alg = cls._algebra_rows(base, rows, rel_rows)
        if init == "mix":
            return (alg + rel_rows) / 2
        if init in ("residual", "residual_p"):
            return cls._algebra_rows(base, rows, rel_rows, residual="mean", scale_k=k, group=group,
                                     precision=init.endswith("_p"), res_rel=res_rel, beta=beta)
        raise ValueError(init)

    @staticmethod
    def _refine_known(model, frozen, new, rows, base, steps, lr, negatives, seed, *, full_pool, weighted,
                      temperature, both) -> None:
        """Adam steps on the new rows under the training loss: every triple corrupted on each side that the
        model knows (that is where the gradient reaches the new entity), tails from the relation's range
        type, heads from the entities that head the relation, filtered against the true triples."""
        gen = torch.Generator().manual_seed(seed)
        n_known = frozen.shape[0]
        _, tails = base.graph.type_pools()
        heads = base.relation_heads()
        idx = base.index
        groups = []  # (row index, mode, candidate ids)
        fold_set = {tuple(x) for x in rows.tolist()}
        for i, (h, r, t) in enumerate(rows.tolist()):
            h_new, t_new = h >= n_known, t >= n_known
            if (h_new and not t_new) or (both and h_new and t_new):  # corrupt the tail
                pool = tails[r]
                bad = set(idx.out.get((h, r), [])) if not h_new else set()
                bad |= {tt for hh, rr, tt in fold_set if hh == h and rr == r}
                keep = [x for x in pool.tolist() if x not in bad]
                if keep:
                    groups.append((i, "tail", torch.tensor(keep)))
            if (t_new and not h_new) or (both and h_new and t_new):  # corrupt the head
                pool = heads[r]
                bad = set(idx.inc.get((t, r), [])) if not t_new else set()
                bad |= {hh for hh, rr, tt in fold_set if tt == t and rr == r}
                keep = [x for x in pool.tolist() if x not in bad]
                if keep:
                    groups.append((i, "head", torch.tensor(keep)))
        if not groups:
            return
        m = len(groups)
        width = max(len(g[2]) for g in groups)
        cand = torch.zeros(m, width, dtype=torch.long)
        mask = torch.zeros(m, width, dtype=torch.bool)
        for j, (_, _, c) in enumerate(groups):
            cand[j, : len(c)] = c
            mask[j, : len(c)] = True
        gi = torch.tensor([g[0] for g in groups])
        is_tail = torch.tensor([g[1] == "tail" for g in groups])
        g_rows = rows[gi]
        r_emb = model.relation.detach()[g_rows[:, 1]][:, None]
        if weighted:  # official subsampling weights, counts from the training graph plus these triples
            w = []
            for h, r, t in g_rows.tolist():
                fh = len(idx.out.get((h, r), [])) + sum(1 for x in fold_set if x[0] == h and x[1] == r)
                ft = len(idx.inc.get((t, r), [])) + sum(1 for x in fold_set if x[2] == t and x[1] == r)
                w.append((1.0 / (fh + ft + 6)) ** 0.5)
            w = torch.tensor(w)
        else:
            w = torch.ones(m)
        w = w / w.sum()
        h_ids, t_ids = g_rows[:, 0:1], g_rows[:, 2:3]
        opt = torch.optim.Adam([new], lr=lr)
        sizes = mask.sum(1)
        for step in range(steps):
            if full_pool:
                pick, ok = cand, mask
            else:
                sel = (torch.rand(m, negatives, generator=gen) * sizes[:, None]).long()
                pick, ok = cand.gather(1, sel), torch.ones(m, negatives, dtype=torch.bool)
            table = torch.cat([frozen, new])
            h, t, negs = F.embedding(h_ids, table), F.embedding(t_ids, table), F.embedding(pick, table)
            pos = model.score_embeddings(h, r_emb, t).squeeze(1)
            neg_score = torch.where(is_tail[:, None], model.score_embeddings(h, r_emb, negs),
                                    model.score_embeddings(negs, r_emb, t))
            p = torch.softmax((neg_score * temperature).masked_fill(~ok, float("-inf")), dim=1).detach()
            neg_term = (p * F.logsigmoid(-neg_score)).sum(dim=1)
            loss = -((w * F.logsigmoid(pos)).sum() + (w * neg_term).sum()) / 2
            opt.zero_grad()
            loss.backward()
            opt.step()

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
