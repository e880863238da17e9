"""Component category odds and the gripper and force prior, counted by hand on the toy graph
(tests/app/kge/conftest.py).

On the toy only the Mugs offer a choice (Body or Handle): both Mugs' Grasps take the body, both Lifts the
handle. Wrenches and Boxes have a body alone and make no pairs. The Grasps take the jaw on the two (metal)
wrenches, the soft gripper on the two (ceramic) mugs, the soft cup on the two (paper) boxes."""

from __future__ import annotations

import math

import pytest
import torch

from app.kge.categories import CategoryExceptions, CategoryOdds, CategoryPrior
from app.kge.graph import IndexedGraph
from app.kge.predict import CandidateIndex, Predictor
from app.kge.siblings import SiblingOdds
from app.kge.state import train_initial


def test_the_pairs_count_which_offered_category_each_labelled_task_took(schema, toy):
    graph = IndexedGraph.build(schema, toy)
    index = CandidateIndex(graph, graph.index(toy))
    odds = CategoryOdds(graph, index, SiblingOdds(graph, index.out, index.inc).category)
    e, wc = graph.entity_id, graph.relation_id["Which_Component"]
    body, handle = e["Body"], e["Handle"]
    assert dict(odds.wins) == {(wc, e["Grasp"], body, handle): 2, (wc, e["Lift"], handle, body): 2}
    # Laplace: a Lift's handle beat the body twice and never lost, (2 + 1) / (0 + 1)
    assert odds.log_odds(wc, e["Lift"], (handle,), {body, handle}) == pytest.approx(math.log(3))
    assert odds.log_odds(wc, e["Lift"], (body,), {body, handle}) == pytest.approx(math.log(1 / 3))
    assert odds.log_odds(wc, e["Lift"], (body,), {body}) == 0.0  # nothing to choose between
    assert odds.log_odds(wc, None, (handle,), {body, handle}) == 0.0  # a task of no known category: even


def test_a_components_score_is_the_models_plus_the_log_odds_of_its_category(schema, toy, tiny_config):
    state = train_initial(schema, toy, *tiny_config)
    predictor, graph = Predictor(state.graph, state.model, toy), state.graph
    eid, wc = graph.entity_id, graph.relation_id["Which_Component"]
    _, cands, categories, _ = predictor.query(eid["Lift_Mug_1"], "Which_Component")
    assert {graph.entities[c]: [graph.entities[k] for k in cats] for c, cats in zip(cands, categories)} == {
        "Mug_Body": ["Body"], "Mug_Handle": ["Handle"]}

    def score(head_row, tail_row):
        with torch.no_grad():
            return float(state.model.score_embeddings(head_row[None], state.model.relation[wc][None], tail_row[None]))

    entity = state.model.entity
    answer = predictor.predict("Lift_Mug_1", ["Which_Component"])["Which_Component"]
    assert dict(zip(answer.names, answer.scores)) == pytest.approx({
        "Mug_Body": score(entity[eid["Lift_Mug_1"]], entity[eid["Mug_Body"]]) + math.log(1 / 3),
        "Mug_Handle": score(entity[eid["Lift_Mug_1"]], entity[eid["Mug_Handle"]]) + math.log(3)}, abs=1e-4)
    assert answer.names[0] == "Mug_Handle"  # what the graph says of Lift_Mug_1
    # a new Lift on a new mug: its category and its new component classes' come from the description
    folded = predictor.fold_in([("Mug", "Instantiate_Object", "Mug_9"), ("Body", "Specify_Component", "Mug_9_Body"),
                                ("Handle", "Specify_Component", "Mug_9_Handle"), ("Mug_9_Body", "Is_Component_Of", "Mug_9"),
                                ("Mug_9_Handle", "Is_Component_Of", "Mug_9"), ("Lift", "Specify_Task", "Lift_Mug_Big"),
                                ("Lift_Mug_Big", "Instantiate_Task", "Lift_Mug_9"), ("Lift_Mug_9", "Include", "Mug_9")])
    answer = folded.predict("Lift_Mug_9", ["Which_Component"])["Which_Component"]
    row = folded.rows[folded.new_names.index("Lift_Mug_9")]
    own = {n: score(row, folded.rows[folded.new_names.index(n)]) for n in ("Mug_9_Body", "Mug_9_Handle")}
    assert dict(zip(answer.names, answer.scores)) == pytest.approx({
        "Mug_9_Body": own["Mug_9_Body"] + math.log(1 / 3), "Mug_9_Handle": own["Mug_9_Handle"] + math.log(3)}, abs=1e-4)
    # an object with a body alone leaves the score the model's
    alone = predictor.fold_in([("Box", "Instantiate_Object", "Box_9"), ("Box_Body", "Is_Component_Of", "Box_9"),
                               ("Lift_Box", "Instantiate_Task", "Lift_Box_9"), ("Lift_Box_9", "Include", "Box_9")])
    answer = alone.predict("Lift_Box_9", ["Which_Component"])["Which_Component"]
    row = alone.rows[alone.new_names.index("Lift_Box_9")]
    assert answer.names == ["Box_Body"] and answer.scores[0] == pytest.approx(score(row, entity[eid["Box_Body"]]), abs=1e-4)


def test_the_prior_counts_what_each_task_category_took_in_each_material(schema, toy):
    graph = IndexedGraph.build(schema, toy)
    index = CandidateIndex(graph, graph.index(toy))
    prior = CategoryPrior(graph, index, SiblingOdds(graph, index.out, index.inc).category)
    e, wg, wf = graph.entity_id, graph.relation_id["Which_Gripper"], graph.relation_id["Which_Force"]
    jaw, soft, metal, ceramic = e["Parallel_Jaw_Gripper"], e["Soft_Gripper"], e["Metal"], e["Ceramic"]
    # among the toy's 3 grippers: both Grasps on metal took the jaw, (2 + 1) / (2 + 3); none the soft gripper
    assert prior.log_prior(wg, e["Grasp"], (metal,), jaw, 3) == pytest.approx(math.log(3 / 5))
    assert prior.log_prior(wg, e["Grasp"], (metal,), soft, 3) == pytest.approx(math.log(1 / 5))
    assert prior.log_prior(wg, e["Grasp"], (metal, ceramic), jaw, 3) == pytest.approx((math.log(3 / 5) + math.log(1 / 5)) / 2)
    assert prior.log_prior(wg, e["Grasp"], (), jaw, 3) == pytest.approx(math.log(3 / 9))  # 2 of the 6 Grasps
    assert prior.log_prior(wf, e["Lift"], (metal,), e["Medium"], 2) == pytest.approx(math.log(3 / 4))
    assert prior.log_prior(wg, None, (metal,), jaw, 3) == pytest.approx(math.log(1 / 3))  # no category: even


def test_the_prior_shares_are_normalised_over_the_candidates(schema, toy):
    graph = IndexedGraph.build(schema, toy)
    index = CandidateIndex(graph, graph.index(toy))
    prior = CategoryPrior(graph, index, SiblingOdds(graph, index.out, index.inc).category)
    e, wg = graph.entity_id, graph.relation_id["Which_Gripper"]
    grippers = (e["Parallel_Jaw_Gripper"], e["Soft_Gripper"], e["Soft_Suction_Cup"])
    assert prior.shares(wg, e["Grasp"], (e["Metal"],), grippers) == pytest.approx([3 / 5, 1 / 5, 1 / 5])
    # over metal and ceramic, the geometric means √(3/5 · 1/5), √(1/5 · 3/5), √(1/5 · 1/5), normalised
    mixed = [math.sqrt(3 / 25), math.sqrt(3 / 25), math.sqrt(1 / 25)]
    assert prior.shares(wg, e["Grasp"], (e["Metal"], e["Ceramic"]), grippers) == pytest.approx([m / sum(mixed) for m in mixed])


def test_a_new_task_takes_the_prior_as_far_as_nothing_labelled_speaks_for_it(schema, toy, tiny_config):
    state = train_initial(schema, toy, *tiny_config)
    predictor, graph = Predictor(state.graph, state.model, toy), state.graph
    e, wg = graph.entity_id, graph.relation_id["Which_Gripper"]
    entity = state.model.entity.detach()
    grippers = ["Parallel_Jaw_Gripper", "Soft_Gripper", "Soft_Suction_Cup"]
    vote = Predictor.VOTE_WEIGHT

    def scores(head, names=grippers):
        with torch.no_grad():
            got = state.model.score_embeddings(head[None, None], state.model.relation[wg][None, None],
                                               entity[[e[g] for g in names]][None]).squeeze(0)
        return dict(zip(names, got.tolist()))

    def own(folded, task):
        return scores(folded.rows[folded.new_names.index(task)])

    # a Grasp on an object of a new class: no sibling, no labelled task on its class — the prior votes alone
    spanner = [("Spanner", "Instantiate_Object", "Spanner_1"), ("Body", "Specify_Component", "Spanner_Body"),
               ("Metal", "Make", "Spanner_Body"), ("Spanner_Body", "Is_Component_Of", "Spanner_1"),
               ("Grasp", "Specify_Task", "Grasp_Spanner"), ("Grasp_Spanner", "Instantiate_Task", "Grasp_Spanner_1"),
               ("Grasp_Spanner_1", "Include", "Spanner_1")]
    folded = predictor.fold_in(spanner)
    assert folded.prior_mass(folded.entity_id("Grasp_Spanner_1")) == 1.0
    answer = folded.predict("Grasp_Spanner_1", ["Which_Gripper"])["Which_Gripper"]
    mine = own(folded, "Grasp_Spanner_1")
    assert dict(zip(answer.names, answer.scores)) == pytest.approx({
        "Parallel_Jaw_Gripper": mine["Parallel_Jaw_Gripper"] + vote * math.log(3 / 5),
        "Soft_Gripper": mine["Soft_Gripper"] + vote * math.log(1 / 5),
        "Soft_Suction_Cup": mine["Soft_Suction_Cup"] + vote * math.log(1 / 5)}, abs=1e-4)
    assert answer.names[0] == "Parallel_Jaw_Gripper"
    # a new wrench in a new task class, on a part nobody labelled a task on: no sibling and no part peer
    # (test_parts.py), but its class's other wrenches are labelled — no prior
    wrench = [("Wrench", "Instantiate_Object", "Wrench_3"), ("Body", "Specify_Component", "Big_Wrench_Body"),
              ("Metal", "Make", "Big_Wrench_Body"), ("Big_Wrench_Body", "Is_Component_Of", "Wrench_3"),
              ("Grasp", "Specify_Task", "Grasp_Big_Wrench"), ("Grasp_Big_Wrench", "Instantiate_Task", "Grasp_Wrench_3"),
              ("Grasp_Wrench_3", "Include", "Wrench_3")]
    folded = predictor.fold_in(wrench)
    assert folded.prior_mass(folded.entity_id("Grasp_Wrench_3")) == 0.0
    answer = folded.predict("Grasp_Wrench_3", ["Which_Gripper"])["Which_Gripper"]
    assert dict(zip(answer.names, answer.scores)) == pytest.approx(own(folded, "Grasp_Wrench_3"), abs=1e-4)
    # a new Grasp_Wrench: its class's two labelled Grasps are siblings, each at odds 55 (all 6 pairs of the
    # toy's same-class Grasps agree, as do all a Grasp's same-class pairs: (6 + 7/8) / (0 + 1/8),
    # test_siblings.py), and both took the jaw, which implies the jaw at 25/27 and each other gripper at 1/27
    # (test_siblings.py); the prior (Grasp on metal) is one voter more: the jaw's share
    # (110 · 25/27 + 3/5) / 111, the others' (110/27 + 1/5) / 111
    folded = predictor.fold_in([("Wrench", "Instantiate_Object", "Wrench_4"), ("Wrench_Body", "Is_Component_Of", "Wrench_4"),
                                ("Grasp_Wrench", "Instantiate_Task", "Grasp_Wrench_4"), ("Grasp_Wrench_4", "Include", "Wrench_4")])
    task = folded.entity_id("Grasp_Wrench_4")
    assert {s: met.odds for s, met in folded.siblings[task].items()} == pytest.approx({e["Grasp_Wrench_1"]: 55.0, e["Grasp_Wrench_2"]: 55.0})
    assert folded.prior_mass(task) == 1.0
    answer = folded.predict("Grasp_Wrench_4", ["Which_Gripper"])["Which_Gripper"]
    mine = own(folded, "Grasp_Wrench_4")
    lent = [scores(entity[e[s]]) for s in ("Grasp_Wrench_1", "Grasp_Wrench_2")]
    share = {"Parallel_Jaw_Gripper": (110 * 25 / 27 + 3 / 5) / 111, "Soft_Gripper": (110 / 27 + 1 / 5) / 111,
             "Soft_Suction_Cup": (110 / 27 + 1 / 5) / 111}
    assert dict(zip(answer.names, answer.scores)) == pytest.approx(
        {g: mine[g] + (lent[0][g] + lent[1][g]) / 2 + vote * math.log(share[g]) for g in grippers}, abs=1e-4)


def _with_bag(toy):
    """The toy plus a canvas bag (body and handle, fabric) whose Grasp takes the handle, as its Lift does:
    an exception, where both mugs' Grasps took the body over the handle."""
    out = [("Bag", "Instantiate_Object", "Bag_1")]
    for cat, comp in (("Body", "Bag_Body"), ("Handle", "Bag_Handle")):
        out += [(cat, "Specify_Component", comp), ("Fabric", "Make", comp), (comp, "Is_Component_Of", "Bag_1")]
    for task in ("Grasp", "Lift"):
        out += [(task, "Specify_Task", f"{task}_Bag"), (f"{task}_Bag", "Instantiate_Task", f"{task}_Bag_1"),
                (f"{task}_Bag_1", "Include", "Bag_1"), (f"{task}_Bag_1", "Which_Gripper", "Parallel_Jaw_Gripper"),
                (f"{task}_Bag_1", "Which_Force", "Medium"), (f"{task}_Bag_1", "Which_Component", "Bag_Handle")]
    return toy + out


def test_an_exception_is_a_task_that_took_what_its_category_usually_passes_over(schema, toy):
    triples = _with_bag(toy)
    graph = IndexedGraph.build(schema, triples)
    index = CandidateIndex(graph, graph.index(triples))
    category = SiblingOdds(graph, index.out, index.inc).category
    exceptions = CategoryExceptions(graph, index, category, CategoryOdds(graph, index, category))
    e, wc = graph.entity_id, graph.relation_id["Which_Component"]
    # a Grasp took the body over the handle twice (the mugs) and the handle over the body once (the bag):
    # the bag's Grasp is the one exception; every Lift took the handle
    assert exceptions.taken == {(wc, e["Grasp_Bag_1"]): [e["Bag_Handle"]]}
    # its one same-object pair: the bag's Lift took what it took
    assert dict(exceptions.pairs) == {(wc, e["Lift"], e["Grasp"]): [1, 1]}
    # a new task on the bag hears it with Laplace's odds (1 + 1) / (0 + 1); on a mug, nothing
    bag = index.candidates(e["Lift_Bag_1"], "Which_Component")
    assert exceptions.votes(wc, e["Lift"], bag) == {e["Bag_Handle"]: 2.0}
    assert exceptions.votes(wc, e["Grasp"], bag) == {e["Bag_Handle"]: 1.0}  # never paired: even odds
    assert exceptions.votes(wc, e["Lift"], index.candidates(e["Lift_Mug_1"], "Which_Component")) == {}


def test_a_new_tasks_component_takes_the_vote_of_its_objects_exceptions(schema, toy, tiny_config):
    triples = _with_bag(toy)
    state = train_initial(schema, triples, *tiny_config)
    predictor, graph = Predictor(state.graph, state.model, triples), state.graph
    e, wc = graph.entity_id, graph.relation_id["Which_Component"]
    # a second Lift on the bag, in a new class: the bag's Grasp votes for the handle at odds 2 against one
    # even-handed voter (1/2 each of the two components)
    folded = predictor.fold_in([("Lift", "Specify_Task", "Lift_Bag_Big"), ("Lift_Bag_Big", "Instantiate_Task", "Lift_Bag_1b"),
                                ("Lift_Bag_1b", "Include", "Bag_1")])
    answer = folded.predict("Lift_Bag_1b", ["Which_Component"])["Which_Component"]
    row = folded.rows[folded.new_names.index("Lift_Bag_1b")]
    entity = state.model.entity.detach()

    def score(tail):
        with torch.no_grad():
            return float(state.model.score_embeddings(row[None], state.model.relation[wc][None], entity[e[tail]][None]))

    offered = {e["Body"], e["Handle"]}
    odds = {t: predictor.category_odds.log_odds(wc, e["Lift"], (e[k],), offered) for t, k in (("Bag_Body", "Body"), ("Bag_Handle", "Handle"))}
    vote = {"Bag_Handle": (2 + 1 / 2) / 3, "Bag_Body": (1 / 2) / 3}
    assert dict(zip(answer.names, answer.scores)) == pytest.approx(
        {t: score(t) + odds[t] + Predictor.VOTE_WEIGHT * math.log(vote[t]) for t in vote}, abs=1e-4)
    assert answer.names[0] == "Bag_Handle"
