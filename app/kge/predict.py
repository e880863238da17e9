"""Ranking the candidates of a parameter relation, for known task instances and — through fold-in — for
objects and tasks the model has never seen."""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor

from app.kg.schema import PathStep
from app.kge.categories import CategoryExceptions, CategoryOdds, CategoryPrior
from app.kge.graph import IndexedGraph, Triple
from app.kge.model import HakeModel
from app.kge.parts import PartPeers
from app.kge.siblings import SiblingOdds


class CandidateIndex:
    """Candidates per (head, parameter relation): the relation's range type, narrowed by `candidates_via`
    (e.g. Which_Component: only the components of the task's object instance)."""

    def __init__(self, graph: IndexedGraph, triples: Tensor | list[tuple[int, int, int]],
                 range_pool: list[list[int]] | None = None) -> None:
        """`triples`: (n, 3) ids; `range_pool`: per relation id, the entity ids of its range type (default:
        the graph's)."""
        self.graph = graph
        self.out: dict[tuple[int, int], list[int]] = defaultdict(list)
        self.inc: dict[tuple[int, int], list[int]] = defaultdict(list)
        self.add(triples.tolist() if isinstance(triples, Tensor) else triples)
        self.range_pool = range_pool if range_pool is not None else [p.tolist() for p in graph.type_pools()[1]]
        self._pool_sets: dict[int, frozenset[int]] = {}  # relation id → its range pool as a set, built once

    def add(self, rows: Iterable[tuple[int, int, int]]) -> None:
        for h, r, t in rows:
            self.out[(h, r)].append(t)
            self.inc[(t, r)].append(h)

    def walk(self, head: int, steps: tuple[PathStep, ...], *, extra: CandidateIndex | None = None) -> set[int]:
        """The entities `steps` lead to from `head` (a step with `inverse` walks from tail to head); a fold-in's
        new triples are in `extra`."""
        frontier = {head}
        for step in steps:
            sid = self.graph.relation_id[step.relation]
            tables = [self.inc if step.inverse else self.out]
            if extra is not None:
                tables.append(extra.inc if step.inverse else extra.out)
            frontier = {n for f in frontier for tab in tables for n in tab.get((f, sid), [])}
        return frontier

    def candidates(self, head: int, relation: str, *, extra: CandidateIndex | None = None) -> list[int]:
        rel = self.graph.schema.relations[relation]
        rid = self.graph.relation_id[relation]
        pool = self.range_pool[rid]
        if not rel.candidates_via:
            return pool
        allowed = [self.pool_set(rid)] + ([extra.pool_set(rid)] if extra is not None else [])
        return sorted(n for n in self.walk(head, rel.candidates_via, extra=extra) if any(n in a for a in allowed))

    def pool_set(self, rid: int) -> frozenset[int]:
        """The range pool of relation `rid` as a set: a walk's end is checked against it (building it per call
        cost ~60 µs on a graph of 3,600 components, for each of the graph's task instances once per version)."""
        found = self._pool_sets.get(rid)
        if found is None:
            found = self._pool_sets[rid] = frozenset(self.range_pool[rid])
        return found

    def categories(self, candidate: int, relation: str, *, extra: CandidateIndex | None = None) -> tuple[int, ...]:
        """The categories of `candidate` under the relation's `category_via` (none without one); a fold-in's
        new candidate finds them in `extra`."""
        via = self.graph.schema.relations[relation].category_via
        if via is None:
            return ()
        sid = self.graph.relation_id[via]
        tables = [self] if extra is None else [self, extra]
        return tuple(sorted({k for tab in tables for k in tab.inc.get((candidate, sid), [])}))


class Query(NamedTuple):
    """One parameter relation to rank for a head."""

    relation: str
    candidates: list[int]
    categories: list[tuple[int, ...]]  # per candidate, its categories (none without a `category_via`)
    context: tuple[int, ...] = ()  # what `prior_via` leads to from the head (its object's materials)


class Sibling(NamedTuple):
    """A labelled sibling of a new task instance: its odds of sharing the task's parameters
    (`SiblingOdds.odds`) and how the two meet — the relation, and whether the new task is its head."""

    odds: float
    relation: int
    is_head: bool


class Evidence(NamedTuple):
    """What a folded-in task's labelled siblings and its category's prior say beside the model
    (`FoldedIn.evidence`); ids are rows of the table `Predictor.rank` scores."""

    rows: dict[int, float]  # each labelled sibling's row → its odds of sharing the task's parameters
    votes: dict[str, dict[int, float]]  # per relation, per candidate: the siblings' odds, each spread over the
    # candidates by what its answer implies (`SiblingOdds.implied`), and the odds of the part's peers that took
    # it (`PartPeers`); for a relation with `candidates_via`, the summed odds of the exceptional siblings on the
    # task's object that took it (`CategoryExceptions`)
    prior: float  # the category prior's mass beside them: 1, or 0 for a task its object's class-mates speak for
    # and no part peer does (`FoldedIn.prior_mass`, `FoldedIn._with_part_peers`)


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
        self.parameter_ids = [graph.relation_id[r.name] for r in graph.schema.parameter_relations]
        # Fold-in works on a handful of d-wide rows at a time, where numpy's per-operation cost is a third of
        # torch's (~20 µs against ~55 µs per closed-form row here); these are views of the frozen tensors.
        self.rows_np = model.entity.detach().numpy()
        self._type_means: dict[str, np.ndarray] = {}
        self._closed_form: np.ndarray | None = None
        self.residuals: dict[tuple[int, frozenset], np.ndarray | None] = {}  # see FoldedIn._sibling_residual

    # Built on first use from the graph's labelled task instances, once per predictor: the model never changes
    # here. `functools.cached_property` keeps each in the instance's __dict__.
    @cached_property
    def sibling_odds(self) -> SiblingOdds:
        """How much each labelled sibling speaks for a new task instance (`app.kge.siblings`)."""
        return SiblingOdds(self.graph, self.index.out, self.index.inc)

    @cached_property
    def category_odds(self) -> CategoryOdds:
        """Which component category the graph's labelled tasks of each task category take over which
        (`app.kge.categories`)."""
        return CategoryOdds(self.graph, self.index, self.sibling_odds.category)

    @cached_property
    def category_exceptions(self) -> CategoryExceptions:
        """Which labelled tasks took a component category their category does not usually take, and what
        that says of their object's other tasks (`app.kge.categories`)."""
        return CategoryExceptions(self.graph, self.index, self.sibling_odds.category, self.category_odds)

    @cached_property
    def part_peers(self) -> PartPeers:
        """What the graph's labelled tasks of each category took on each component class (`app.kge.parts`)."""
        return PartPeers(self.graph, self.index, self.sibling_odds.category)

    @cached_property
    def category_prior(self) -> CategoryPrior:
        """Which gripper and force the graph's labelled tasks of each task category took (`app.kge.categories`)."""
        return CategoryPrior(self.graph, self.index, self.sibling_odds.category)

    def warm(self) -> None:
        """Build the per-version counts now, before the first request needs them: on a graph 25 times the seed's
        they take ~2 s, which the first prediction after an activation paid (and every request arriving
        meanwhile computed again)."""
        for name in ("sibling_odds", "category_odds", "category_exceptions", "part_peers", "category_prior"):
            getattr(self, name)

    def labelled(self, entity: int) -> bool:
        """Whether the graph holds any parameter triple of `entity` (a task instance's gripper, force, ...)."""
        return any(self.index.out.get((entity, r)) for r in self.parameter_ids)

    def type_mean(self, type_name: str) -> np.ndarray:
        """The mean trained row of an entity type (of all entities if it has none): where a new entity
        starts before its description places it. Cached: the model never changes here."""
        if type_name not in self._type_means:
            pool = self.graph.ids_of_type(type_name).numpy()
            self._type_means[type_name] = (self.rows_np[pool] if len(pool) else self.rows_np).mean(axis=0)
        return self._type_means[type_name]

    def closed_form_terms(self) -> np.ndarray:
        """Per (role, relation) — row `role · R + relation`, role 1 when the solved entity is the head — the
        terms of `FoldedIn._estimate`: [phase offset | modulus coefficient a | a·b-factor | a²], each d wide.
        Computed once per predictor from r_p, |r_m| and the clamped mixture bias r_b (0 without bias)."""
        if self._closed_form is None:
            c = self.model.config
            d = c.dim
            rel = self.model.relation.detach()
            r_p, r_m, r_b = rel[:, :d], rel[:, d:2 * d].abs(), rel[:, 2 * d:]
            r_b = torch.maximum(r_b.clamp(max=1.0), -r_m) if c.use_bias else torch.zeros_like(r_b)
            # tail solved from a known head: t_p = h_p + r_p, h_m (r_m + r_b) = t_m (1 − r_b) → a = 1 − r_b, b = h_m (r_m + r_b)
            # head solved from a known tail: h_p = t_p − r_p, a = r_m + r_b, b = t_m (1 − r_b)
            as_tail = (r_p, 1 - r_b, r_m + r_b)
            as_head = (-r_p, r_m + r_b, 1 - r_b)
            self._closed_form = torch.cat([torch.cat([off, a, a * bf, a * a], dim=1)
                                           for off, a, bf in (as_tail, as_head)]).numpy()
        return self._closed_form

    def query(self, head: int, relation: str, *, extra: CandidateIndex | None = None) -> Query:
        """The candidates of (head, relation, ?), for a relation with a `category_via` their categories, and
        with a `prior_via` the head's context."""
        rel = self.graph.schema.relations[relation]
        cands = self.index.candidates(head, relation, extra=extra)
        categories = [self.index.categories(c, relation, extra=extra) for c in cands] if rel.category_via else []
        context = tuple(sorted(self.index.walk(head, rel.prior_via, extra=extra))) if rel.prior_via else ()
        return Query(relation, cands, categories, context)

    # How much the siblings' and the prior's vote (`rank`) counts against the model's scores. On 10-fold Table 3
    # the force read 0.971 / 0.973 (training seeds 0 / 1) at 1, 0.973 at 2 and 0.976 from 3 to 16; from 8 on,
    # the §4.3 suite's new sandwich box loses its tasks to the jaw, which only the model's rows point away from
    # (all three 0.880 → 0.848 with seed 0).
    VOTE_WEIGHT = 4.0
    # The vote enters as VOTE_WEIGHT × a log share, which sharpens the softmax by about that factor: on 10-fold
    # Table 3 the folded-in gripper and force read a mean probability of 0.996 and 0.997 for an accuracy of
    # 0.970 and 0.976. So their probabilities are the softmax of the scores over this temperature — fitted by
    # the log loss of those answers (training seed 0; grid 3–7 by 0.05): 4.8 in session 10, refitted to 4.2 when
    # the vote came to spread each sibling's odds by what its answer implies (session 12; log loss 0.084 against
    # 0.086 at 4.8); checked on training seed 1, the §4.3 suite and the dev set (README, "How sure it is"). The
    # ranking, and so every accuracy, is unchanged.
    VOTE_TEMPERATURE = 4.2

    @torch.inference_mode()
    def rank(self, head: int, queries: list[Query], entity: Tensor, names: list[str],
             evidence: Evidence | None = None, category: int | None = None) -> dict[str, Ranked]:
        """Each query (relation, candidate ids, their categories, the head's context) ranked for `head`, all
        candidates scored in one batched call: a known task's three parameters cost one pass over the
        candidates, not three.

        Where the candidates have categories (a `category_via` relation: the component), a candidate's score
        adds the log odds that a task of `category` (the head's task category) takes its category over each
        other one offered (`app.kge.categories`). On 10-fold Table 3 the component 0.966 → 0.992, on the §4.3
        suite 0.930 → 1.000, on the dev set 0.983 → 1.000; labelled tasks keep their answers
        (docs/measurements.md).

        `evidence` (a folded-in task's, `FoldedIn.evidence`; None for a labelled task): where the relation's
        candidates do not depend on the task (no `candidates_via`: the gripper, the force), a candidate's score
        adds
        - the siblings' weighted mean score for it: what their own trained rows say, beside the residual they
          lend the new row;
        - `VOTE_WEIGHT` times the log of its share of a vote: each sibling spreads its odds over the candidates
          by what the parameter the graph gives it implies for a task of this category
          (`SiblingOdds.implied`), and the category's prior (`CategoryPrior.shares`; uniform without a
          `prior_via`) spreads a mass of `evidence.prior`:
          log((Σ odds · P(candidate | the sibling's parameter) + mass · prior share) / (Σ odds + mass)).
        The vote reads what the siblings took where their rows only approximate it: a Grasp whose row holds
        its Medium by a small margin lent less than the Weak of the object's Pull and Rotate, whose rows hold
        theirs by a large one, though the Grasp's odds for a Lift were 66 against their 11 (10-fold Table 3:
        the force 0.970 → 0.976). Read through what it implies rather than as it stands, a Grasp at Strong
        votes for its object's Push at Medium, as a drag carries less than a lift (the force 0.973 → 0.974).
        Its mass sets how far the siblings are trusted: a Squeeze's siblings, at small odds, leave the prior
        most of its say. The component's candidates are the task's object's own.

        Probabilities are the softmax of the scores over the candidates — for a relation that took the vote, of
        the scores divided by `VOTE_TEMPERATURE`."""
        ids = [c for q in queries for c in q.candidates]
        if ids:
            rel = torch.tensor([self.graph.relation_id[q.relation] for q in queries for _ in q.candidates], dtype=torch.long)
            flat = self.model.score_embeddings(entity[head][None, None], self.model.relation[rel][None],
                                               entity[torch.tensor(ids, dtype=torch.long)][None]).squeeze(0).tolist()
        lent = self._peer_scores(queries, entity, evidence.rows) if evidence and evidence.rows else {}
        out, at = {}, 0
        for relation, cands, categories, context in queries:
            scores, at = flat[at:at + len(cands)] if cands else [], at + len(cands)
            if relation in lent:
                scores = [a + b for a, b in zip(scores, lent[relation])]
            temperature = 1.0
            own_candidates = bool(self.graph.schema.relations[relation].candidates_via)
            if evidence is not None and evidence.prior and cands and not own_candidates:
                scores = [s + self.VOTE_WEIGHT * math.log(v) for s, v in zip(scores, self._vote(relation, cands, names, context, category, evidence))]
                temperature = self.VOTE_TEMPERATURE
            elif evidence is not None and own_candidates and (votes := evidence.votes.get(relation)):
                # the object's exceptions (`CategoryExceptions`), against one voter spread evenly
                total = sum(votes.values()) + 1.0
                scores = [s + self.VOTE_WEIGHT * math.log((votes.get(c, 0.0) + 1 / len(cands)) / total) for s, c in zip(scores, cands)]
            if any(categories):
                offered, rid = {k for cats in categories for k in cats}, self.graph.relation_id[relation]
                scores = [s + self.category_odds.log_odds(rid, category, cats, offered) for s, cats in zip(scores, categories)]
            order = sorted(range(len(cands)), key=scores.__getitem__, reverse=True)
            top = max(scores, default=0.0)
            weights = [math.exp((s - top) / temperature) for s in scores]
            total = sum(weights)
            out[relation] = Ranked([names[cands[i]] for i in order], [scores[i] for i in order],
                                   [weights[i] / total for i in order])
        return out

    def _vote(self, relation: str, cands: list[int], names: list[str], context: tuple[int, ...], category: int | None,
              evidence: Evidence) -> list[float]:
        """Each candidate's share of the siblings' and the prior's vote (see `rank`)."""
        rid = self.graph.relation_id[relation]
        if self.graph.schema.relations[relation].prior_via:
            ids = self.graph.entity_id
            base = self.category_prior.shares(rid, category, context, tuple(ids.get(names[c], -1) for c in cands))
        else:
            base = [1 / len(cands)] * len(cands)
        votes = evidence.votes.get(relation, {})
        total = sum(votes.values()) + evidence.prior
        return [(votes.get(c, 0.0) + evidence.prior * b) / total for c, b in zip(cands, base)]

    def _peer_scores(self, queries: list[Query], entity: Tensor, peers: dict[int, float]) -> dict[str, list[float]]:
        """Per relation without `candidates_via`, each candidate's mean score from the `peers` rows, weighted,
        in one batched call (see `rank`)."""
        schema = self.graph.schema
        shared = [(q.relation, q.candidates) for q in queries if q.candidates and not schema.relations[q.relation].candidates_via]
        if not shared:
            return {}
        rows, weights = list(peers), torch.tensor(list(peers.values()), dtype=entity.dtype)
        rel = torch.tensor([self.graph.relation_id[r] for r, cands in shared for _ in cands], dtype=torch.long)
        tails = torch.tensor([c for _, cands in shared for c in cands], dtype=torch.long)
        scores = self.model.score_embeddings(entity[torch.tensor(rows, dtype=torch.long)][:, None], self.model.relation[rel][None],
                                             entity[tails][None])  # (peers, candidates)
        mean = ((weights[:, None] * scores).sum(dim=0) / weights.sum()).tolist()
        out, at = {}, 0
        for r, cands in shared:
            out[r], at = mean[at:at + len(cands)], at + len(cands)
        return out

    def predict(self, task_instance: str, relations: Iterable[str]) -> dict[str, Ranked]:
        """Ranked candidates of each relation for a task instance the model knows.

        A task instance the graph holds without any parameter triple (e.g. a fold's held-out tasks in Table 3)
        was trained only on its description, which places it near its object's other tasks whatever their
        parameters. It is answered like a new one instead: folded in from that description, taking on its
        labelled siblings' residuals. On 10-fold Table 3 this lifted all three 0.827 → 0.843 and the force
        0.894 → 0.918 with the siblings' plain mean; weighted by their odds of agreeing, with their own scores
        lent to the gripper and force (`rank`), 0.922 and 0.965; with the category odds for the component, all
        three 0.938; with the category prior for the gripper and force, 0.946, the force 0.970; with the
        siblings' and the prior's vote, 0.950 and 0.976 (docs/measurements.md)."""
        head = self.graph.entity_id[task_instance]
        if not self.labelled(head):
            return self._placed(task_instance).predict(self.PLACED, relations)
        return self.rank(head, [self.query(head, r) for r in relations], self.model.entity.detach(), self.graph.entities,
                         category=self.sibling_odds.category(head))

    PLACED = "\x00placed"  # the stand-in name of a known task instance answered through the fold-in

    def _placed(self, task_instance: str) -> FoldedIn:
        """The task's triples in the graph, with the task renamed to `PLACED`, folded in."""
        head = self.graph.entity_id[task_instance]
        names, rels = self.graph.entities, self.graph.relations
        description = [(self.PLACED, rels[r], names[t]) for r in range(len(rels)) for t in self.index.out.get((head, r), [])]
        description += [(names[h], rels[r], self.PLACED) for r in range(len(rels)) for h in self.index.inc.get((head, r), [])]
        return FoldedIn.fit(self, description)

    def fold_in(self, triples: list[Triple]) -> FoldedIn:
        """Place the entities in `triples` the model does not know, against the frozen model.

        Rows are solved in closed form from the HAKE relation algebra over the description triples; a new
        task instance then takes on the residuals of its labelled siblings (the task class's other instances,
        the object's other tasks), weighted by the odds that each shares its parameters (`app.kge.siblings`),
        and its answer their scores and their and its category prior's vote for the gripper and force, and the
        category odds for the component (`rank`); the labelled tasks of its category on the component class it
        takes vote for the gripper and force too (`app.kge.parts`).
        No gradient steps: refining by the training loss from there measured worse on the §4.3 suite and on
        the held-out dev set (`irmkg bench foldin`). No existing parameter changes."""
        return FoldedIn.fit(self, triples)


class FoldedIn:
    """A frozen model plus embeddings for a handful of new entities; answers like a `Predictor`."""

    def __init__(self, base: Predictor, names: list[str], types: list[str], rows: Tensor,
                 triples: list[tuple[int, int, int]], siblings: dict[int, dict[int, Sibling]], seconds: float) -> None:
        """`triples`: the description as id triples; `siblings`: per new task instance, its labelled siblings
        (`_sibling_weights`)."""
        self.base, self.new_names, self.new_types, self.rows, self.seconds = base, names, types, rows, seconds
        self.triples = triples
        self.siblings = siblings
        self.n_known = base.graph.num_entities
        self.name_id = {n: self.n_known + i for i, n in enumerate(names)}
        by_type: dict[str, list[int]] = defaultdict(list)
        for i, t in enumerate(types):
            by_type[t].append(self.n_known + i)
        schema = base.graph.schema
        self.extra = CandidateIndex(base.graph, triples, [by_type.get(schema.relations[r].range, []) for r in base.graph.relations])

    def entity_id(self, name: str) -> int:
        return self.name_id[name] if name in self.name_id else self.base.graph.entity_id[name]

    def predict(self, task_instance: str, relations: Iterable[str]) -> dict[str, Ranked]:
        """Like `Predictor.predict`. The component (the relation whose candidates are the task's object's own) is
        ranked first, also when not asked for: the labelled tasks of the task's category on the component class
        it takes then vote for the gripper and force beside its siblings (`app.kge.parts`)."""
        relations = list(relations)
        head = self.entity_id(task_instance)
        graph = self.base.graph
        part = self.base.part_peers.part
        asked = relations if part is None or graph.relations[part] in relations else [*relations, graph.relations[part]]
        queries = [self.base.query(head, r, extra=self.extra) for r in asked]
        # Only the rows this answer needs, renumbered: cheaper than a copy of the whole entity table.
        siblings = self.siblings.get(head, {})
        ids = list(dict.fromkeys([head, *(c for q in queries for c in q.candidates), *siblings]))
        local = {g: i for i, g in enumerate(ids)}
        frozen, n = self.base.model.entity.detach(), self.n_known
        table = torch.stack([frozen[g] if g < n else self.rows[g - n] for g in ids])
        names = [graph.entities[g] if g < n else self.new_names[g - n] for g in ids]
        category = self.base.sibling_odds.category(head, self.triples if head >= n else ())
        evidence = self.evidence(head, queries, local, category)
        renumbered = [q._replace(candidates=[local[c] for c in q.candidates]) for q in queries]
        own = [bool(graph.schema.relations[q.relation].candidates_via) for q in queries]
        out = self.base.rank(0, [q for q, o in zip(renumbered, own) if o], table, names, evidence, category)
        if part is not None and (taken := out.get(graph.relations[part])) and taken.names:
            evidence = self._with_part_peers(evidence, head, self.entity_id(taken.names[0]), queries, local, category)
        out |= self.base.rank(0, [q for q, o in zip(renumbered, own) if not o], table, names, evidence, category)
        return {r: out[r] for r in relations}

    def _with_part_peers(self, evidence: Evidence, task: int, part: int, queries: list[Query], local: dict[int, int],
                         category: int | None) -> Evidence:
        """`evidence` with the votes of the labelled tasks of `category` that took component class `part`
        (`PartPeers.peers`; none for a component class the model has never seen) for what they took, in the
        relations whose candidates do not depend on the task.

        Where they speak (odds above 0), the category prior keeps its say beside them at its usual mass of 1, as
        beside siblings — also for a task `prior_mass` gives none, one with no labelled sibling on an object whose
        class-mates are labelled: there the vote was silent and the model alone placed the task near them
        (objects held out whole: a new M6 bolt's Grasp takes the Medium of the machine screws' Grasps on the
        same threaded shank, where the model alone said Strong; docs/measurements.md, "The peers where nothing
        else votes")."""
        objects = self.base.index.out.get((task, self.base.part_peers.on_object)) \
            or self.extra.out.get((task, self.base.part_peers.on_object), [])
        peers = self.base.part_peers.peers(category, part, objects[0] if objects else None,
                                           {task, *self.siblings.get(task, {})})
        if not sum(peers.values()):
            return evidence
        out, rid = self.base.index.out, self.base.graph.relation_id
        votes = dict(evidence.votes)
        for q in queries:
            if self.base.graph.schema.relations[q.relation].candidates_via:
                continue
            tally = votes[q.relation] = defaultdict(float, votes.get(q.relation, {}))
            offered = set(q.candidates)
            for t, odds in peers.items():
                for tail in out.get((t, rid[q.relation]), []):
                    if tail in offered:
                        tally[local[tail]] += odds
        return evidence._replace(votes=votes, prior=1.0)

    def evidence(self, task: int, queries: list[Query], local: dict[int, int], category: int | None) -> Evidence:
        """New task `task`'s labelled siblings with their odds, what each took for the queried relations whose
        candidates do not depend on the task (the gripper, the force), the votes of its object's exceptions
        for a task of `category` (its task category) where they do (the component), and the prior's mass
        (`prior_mass`), in the rows `local` numbers (see `Predictor.rank`)."""
        siblings, out, rid = self.siblings.get(task, {}), self.base.index.out, self.base.graph.relation_id
        odds = self.base.sibling_odds
        votes: dict[str, dict[int, float]] = {}
        for q in queries:
            if self.base.graph.schema.relations[q.relation].candidates_via:
                found = self.base.category_exceptions.votes(rid[q.relation], category, q.candidates)
                if found:
                    votes[q.relation] = {local[c]: w for c, w in found.items()}
                continue
            tally = votes[q.relation] = defaultdict(float)
            for s, met in siblings.items():
                for t in out.get((s, rid[q.relation]), []):
                    implied = odds.implied(met.relation, met.is_head, category, odds.category(s), rid[q.relation], t, q.candidates)
                    for c, p in zip(q.candidates, implied):
                        tally[local[c]] += met.odds * p
        return Evidence({local[g]: met.odds for g, met in siblings.items()}, votes, self.prior_mass(task))

    def prior_mass(self, task: int) -> float:
        """How much the category prior (`CategoryPrior`) votes for new task `task`: as one more sibling at even
        odds, 1 — against a Squeeze's siblings, whose odds of sharing its gripper are small, nearly alone;
        against a Pull's Push, which always shares it, hardly at all. Without a labelled sibling, 1 if no task
        on an instance of its object's class is labelled either (`CategoryPrior.CLASSMATES`), else 0: the model
        places it near those (measured on the §4.3 suite: a new paper cup's Lift) — unless the part's peers
        speak (`_with_part_peers`)."""
        if self.siblings.get(task):
            return 1.0
        mates = self.base.index.walk(task, CategoryPrior.CLASSMATES, extra=self.extra)
        return 0.0 if any(map(self.base.labelled, mates)) else 1.0

    # New entities of these types also take on their labelled siblings' residuals (what training put into a
    # task instance beyond its description: its parameters). For objects and components it measured no
    # better and costs ~30 ms.
    RESIDUAL_TYPES = ("Task_Instance",)

    @classmethod
    def fit(cls, base: Predictor, triples: list[Triple]) -> FoldedIn:
        t0 = time.perf_counter()
        graph = base.graph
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
        rows = [(eid(h), graph.relation_id[r], eid(t)) for h, r, t in triples]
        new, siblings = cls._initial_rows(base, names, types, rows)
        return cls(base, names, types, new, rows, siblings, time.perf_counter() - t0)

    @staticmethod
    def _estimate(base: Predictor, items: list[tuple[int, bool, np.ndarray]], fallback_modulus: np.ndarray) -> np.ndarray | None:
        """The closed-form row of an entity from triples whose other side is placed. `items`: (relation id,
        the entity is the head, the other side's row). Each triple gives a phase estimate (h_p + r_p = t_p,
        Eq. 4 at distance 0) and a linear modulus constraint h_m (r_m + r_b) = t_m (1 − r_b) (the mixture-bias
        form of `functional.hake_distance_parts`; r_b = 0 without bias). Phases are averaged on the circle,
        moduli solved by least squares per dimension."""
        if not items:
            return None
        d = base.model.config.dim
        scale = math.pi / base.model.config.embedding_range
        n_rel = base.model.relation.shape[0]
        terms = base.closed_form_terms()[[r + n_rel * is_head for r, is_head, _ in items]]
        other = np.stack([e for _, _, e in items])
        phase = (other[:, :d] + terms[:, :d]) * scale
        phase = np.arctan2(np.sin(phase).sum(axis=0), np.cos(phase).sum(axis=0)) / scale
        num, den = (other[:, d:] * terms[:, 2 * d:3 * d]).sum(axis=0), terms[:, 3 * d:].sum(axis=0)
        modulus = np.where(den > 1e-6, num / np.maximum(den, 1e-6), fallback_modulus)
        return np.concatenate([phase, modulus])

    @staticmethod
    def _sibling_weights(base: Predictor, gid: int, row_list: list[tuple[int, int, int]]) -> dict[int, Sibling]:
        """The labelled siblings of new task instance `gid` — the known task instances that share its class or
        its object — with the odds `Predictor.sibling_odds` gives each of sharing its parameters (met two
        ways, the better). Unlabelled siblings (no parameter triple) carry no parameters and are left out."""
        idx, odds, n_known = base.index, base.sibling_odds, base.graph.num_entities
        category = odds.category(gid, row_list)
        found: dict[int, Sibling] = {}
        for h, r, t in row_list:
            if gid in (h, t) and h != t and (other := t if h == gid else h) < n_known:
                for s in idx.inc.get((other, r), []) if h == gid else idx.out.get((other, r), []):
                    if base.labelled(s):
                        met = Sibling(odds.odds(r, h == gid, category, odds.category(s)), r, h == gid)
                        if s not in found or met.odds > found[s].odds:
                            found[s] = met
        return found

    @classmethod
    def _sibling_residual(cls, base: Predictor, gid: int, row_list: list[tuple[int, int, int]],
                          siblings: dict[int, Sibling]) -> np.ndarray | None:
        """What training put into the labelled siblings of new entity `gid` beyond their descriptions — each
        sibling's trained row minus its own closed form from the same kinds of triples — averaged with the
        siblings' odds."""
        model, idx = base.model, base.index
        frozen = base.rows_np
        d = model.config.dim
        period = 2 * model.config.embedding_range  # of a phase in stored units
        kinds = frozenset((r, h == gid) for h, r, t in row_list if gid in (h, t) and h != t)
        total, weighted = 0.0, None
        for s, (w, *_) in siblings.items():
            # A sibling's residual depends on the frozen model only: computed once per predictor.
            if (s, kinds) not in base.residuals:
                items = [(r, is_head, frozen[x]) for r, is_head in kinds
                         for x in (idx.out.get((s, r), []) if is_head else idx.inc.get((s, r), []))]
                e = cls._estimate(base, items, frozen[s, d:])
                delta = None
                if e is not None:
                    delta = frozen[s] - e
                    delta[:d] = np.remainder(delta[:d] + period / 2, period) - period / 2
                base.residuals[(s, kinds)] = delta
            if (delta := base.residuals[(s, kinds)]) is not None:
                weighted = delta * w if weighted is None else weighted + delta * w
                total += w
        return None if weighted is None else weighted / total

    @classmethod
    def _initial_rows(cls, base: Predictor, names: list[str], types: list[str],
                      row_list: list[tuple[int, int, int]]) -> tuple[Tensor, dict[int, dict[int, Sibling]]]:
        """Closed-form rows (`_estimate`) in two sweeps: first in order of reachability from the known graph,
        then again with every neighbour placed (a task on a new object sees the object's row). New task
        instances then add the weighted mean residual of their labelled siblings (`_sibling_residual`), taken
        relative to the new row, so phases need no unwrapping. An entity no triple connects to a placed one
        keeps the mean of its type."""
        frozen = base.rows_np
        n_known, d = frozen.shape[0], base.model.config.dim
        out = np.stack([base.type_mean(ty) for ty in types]) if types else np.empty((0, frozen.shape[1]), frozen.dtype)
        fallback = out.copy()
        placed: set[int] = set()
        # A row is solved again only when what it was solved from changed: which of its new neighbours are
        # placed, and how often each was (re)solved since. Its known neighbours never change.
        new_neighbours: list[list[int]] = [[] for _ in names]
        for h, _, t in row_list:
            if h != t and h >= n_known and t >= n_known:
                new_neighbours[h - n_known].append(t - n_known)
                new_neighbours[t - n_known].append(h - n_known)
        solved = [0] * len(names)
        solved_from: dict[int, tuple] = {}

        def inputs(j: int) -> tuple:
            return tuple((o, solved[o]) for o in new_neighbours[j] if o in placed)

        def items_of(gid: int) -> list[tuple[int, bool, np.ndarray]]:
            items = []
            for h, r, t in row_list:
                if gid not in (h, t) or h == t:
                    continue
                other = t if h == gid else h
                if other >= n_known and other - n_known not in placed:
                    continue
                items.append((r, h == gid, frozen[other] if other < n_known else out[other - n_known]))
            return items

        for _ in range(len(names)):
            grew = False
            for j in range(len(names)):
                if j not in placed and (e := cls._estimate(base, items_of(n_known + j), fallback[j, d:])) is not None:
                    solved_from[j] = inputs(j)
                    out[j] = e
                    placed.add(j)
                    solved[j] += 1
                    grew = True
            if not grew:
                break
        for j in sorted(placed):
            if inputs(j) != solved_from[j]:
                out[j] = cls._estimate(base, items_of(n_known + j), fallback[j, d:])
                solved[j] += 1

        siblings: dict[int, dict[int, Sibling]] = {}
        for j, ty in enumerate(types):
            if ty in cls.RESIDUAL_TYPES and j in placed:
                siblings[n_known + j] = cls._sibling_weights(base, n_known + j, row_list)
                delta = cls._sibling_residual(base, n_known + j, row_list, siblings[n_known + j])
                if delta is not None:
                    out[j] = out[j] + delta
        return torch.from_numpy(out), siblings
