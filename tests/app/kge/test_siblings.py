"""Sibling odds counted by hand on the toy graph (tests/app/kge/conftest.py).

On the toy, every object has a Grasp and a Lift: a Wrench's and a Box's take the same gripper, force and
component (their only one), a Mug's Grasp takes its body and its Lift its handle. Instances of one task
class (Grasp_Mug on Mug_1 and Mug_2) always agree."""

from __future__ import annotations

import math

import pytest
import torch

from app.kge.graph import IndexedGraph
from app.kge.predict import CandidateIndex, Predictor
from app.kge.siblings import SiblingOdds
from app.kge.state import train_initial


def _odds(schema, triples):
    graph = IndexedGraph.build(schema, triples)
    index = CandidateIndex(graph, graph.index(triples))
    return graph, SiblingOdds(graph, index.out, index.inc)


def test_the_odds_count_the_graphs_sibling_pairs_backed_off_to_the_categorys_pooled_agreement(schema, toy):
    graph, odds = _odds(schema, toy)
    e, r = graph.entity_id, graph.relation_id
    grasp, lift = e["Grasp"], e["Lift"]
    assert SiblingOdds.PSEUDO_PAIRS == 1.0  # the figures below are for one pseudo-pair
    # the same object: 6 ordered (Grasp, Lift) pairs, 4 agree (Wrenches, Boxes); a Grasp meets no other
    # category on its object, so its pooled agreement is the same 4 of 6, Laplace-smoothed: m = 5/8
    assert odds.counts[(r["Include"], True, grasp, lift)] == [4, 6]
    assert odds.pooled[(r["Include"], True, grasp)] == [4, 6]
    assert odds.odds(r["Include"], True, grasp, lift) == pytest.approx((4 + 5 / 8) / (2 + 3 / 8))  # 37/19
    assert odds.odds(r["Include"], True, lift, grasp) == pytest.approx(37 / 19)
    # the same task class: 3 classes × 2 ordered pairs, all agree: m = 7/8
    assert odds.counts[(r["Instantiate_Task"], False, grasp, grasp)] == [6, 6]
    assert odds.odds(r["Instantiate_Task"], False, grasp, grasp) == pytest.approx((6 + 7 / 8) / (0 + 1 / 8))  # 55
    # never seen together: the odds of the category's pooled agreement, 5/8 against 3/8
    assert odds.odds(r["Include"], True, grasp, grasp) == pytest.approx(5 / 3)
    # a task of no known category has no pairs at all: even odds (Laplace's m = 1/2)
    assert odds.odds(r["Include"], True, None, grasp) == pytest.approx(1.0)


def test_what_a_siblings_answer_implies_is_counted_on_the_same_pairs_and_backed_off_alike(schema, toy):
    graph, odds = _odds(schema, toy)
    e, r = graph.entity_id, graph.relation_id
    grippers = [e["Soft_Gripper"], e["Parallel_Jaw_Gripper"], e["Soft_Suction_Cup"]]
    # a Lift whose object's Grasp took the soft gripper: on the toy that happened twice (the mugs) and both
    # Lifts took it too; a Lift meets no other category on its object, so the pooled count is the same:
    # m = (2 + 1/3) / (2 + 1) = 7/9 for the soft gripper, (0 + 1/3) / 3 = 1/9 for each other, and
    # P = (2 + 7/9) / (2 + 1) = 25/27, (0 + 1/9) / 3 = 1/27
    assert odds.implied(r["Include"], True, e["Lift"], e["Grasp"], r["Which_Gripper"], e["Soft_Gripper"], grippers) \
        == pytest.approx([25 / 27, 1 / 27, 1 / 27])
    # a Lift beside a Lift was never seen: the pooled estimate alone
    assert odds.implied(r["Include"], True, e["Lift"], e["Lift"], r["Which_Gripper"], e["Soft_Gripper"], grippers) \
        == pytest.approx([7 / 9, 1 / 9, 1 / 9])
    # the Grasp's Weak (the boxes) for a Lift: Medium (0 + (0 + 1/2) / 3) / 3 = 1/18, Weak 17/18
    assert odds.implied(r["Include"], True, e["Lift"], e["Grasp"], r["Which_Force"], e["Weak"], [e["Medium"], e["Weak"]]) \
        == pytest.approx([1 / 18, 17 / 18])
    # a task of no known category has no pairs: the candidates evenly
    assert odds.implied(r["Include"], True, None, e["Grasp"], r["Which_Force"], e["Weak"], [e["Medium"], e["Weak"]]) \
        == pytest.approx([1 / 2, 1 / 2])


def test_a_sibling_votes_for_what_its_answer_implies_not_for_its_answer(schema, toy, tiny_config):
    """Two anvils whose Grasp takes Strong and Push Medium (a drag carries a fraction of a lift's load): a
    third anvil's new Push, whose only sibling is its Grasp at Strong, gets that Grasp's vote for Medium."""
    anvils = []
    for i in (1, 2, 3):
        obj = f"Anvil_{i}"
        anvils += [("Anvil", "Instantiate_Object", obj), ("Body", "Specify_Component", "Anvil_Body"),
                   ("Metal", "Make", "Anvil_Body"), ("Anvil_Body", "Is_Component_Of", obj)]
        for task, force in (("Grasp", "Strong"), ("Push", "Medium"))[:2 if i < 3 else 1]:
            ti = f"{task}_{obj}"
            anvils += [(task, "Specify_Task", f"{task}_Anvil"), (f"{task}_Anvil", "Instantiate_Task", ti), (ti, "Include", obj),
                       (ti, "Which_Gripper", "Parallel_Jaw_Gripper"), (ti, "Which_Force", force), (ti, "Which_Component", "Anvil_Body")]
    triples = toy + anvils
    state = train_initial(schema, triples, *tiny_config)
    predictor, graph = Predictor(state.graph, state.model, triples), state.graph
    e, r = graph.entity_id, graph.relation_id
    forces = [e["Medium"], e["Strong"], e["Weak"]]
    # the two anvils' (Push, Grasp) pairs: Grasp Strong, Push Medium — never all three alike, 0 of 2 (a Push
    # meets only Grasps on its object: m = 1/4), odds (0 + 1/4) / (2 + 3/4) = 1/11; the Strong implies Medium
    # at (2 + 7/9) / 3 = 25/27 and Strong and Weak at 1/27 each
    odds = predictor.sibling_odds
    assert odds.odds(r["Include"], True, e["Push"], e["Grasp"]) == pytest.approx(1 / 11)
    assert odds.implied(r["Include"], True, e["Push"], e["Grasp"], r["Which_Force"], e["Strong"], forces) \
        == pytest.approx([25 / 27, 1 / 27, 1 / 27])
    # a new Push on the third anvil, of a new class: its object's Grasp is its only sibling. The prior (Pushes
    # on metal: Medium twice) shares Medium (2 + 1) / (2 + 3) = 3/5, Strong and Weak 1/5 each.
    folded = predictor.fold_in([("Push", "Specify_Task", "Push_Anvil_Big"), ("Push_Anvil_Big", "Instantiate_Task", "Push_Anvil_3"),
                                ("Push_Anvil_3", "Include", "Anvil_3")])
    task = folded.entity_id("Push_Anvil_3")
    assert {s: met.odds for s, met in folded.siblings[task].items()} == pytest.approx({e["Grasp_Anvil_3"]: 1 / 11})
    answer = folded.predict("Push_Anvil_3", ["Which_Force"])["Which_Force"]
    row = folded.rows[folded.new_names.index("Push_Anvil_3")]
    w = 1 / 11
    # beside them, the part's peers (`app.kge.parts`): the other anvils' Pushes on Anvil_Body took Medium; the one
    # pair of Pushes on one component class agrees, odds (1 + 1) / (0 + 1) = 2 each, and their objects' Grasps
    # were handled like Anvil_3's (a share of 1)
    peers = 2 + 2
    assert predictor.part_peers.peers(e["Push"], e["Anvil_Body"], e["Anvil_3"], {task}) \
        == pytest.approx({e["Push_Anvil_1"]: 2, e["Push_Anvil_2"]: 2})
    total = w + peers + 1
    share = {"Medium": (w * 25 / 27 + peers + 3 / 5) / total, "Strong": (w / 27 + 1 / 5) / total, "Weak": (w / 27 + 1 / 5) / total}
    with torch.no_grad():
        def score(head, tail):
            return float(state.model.score_embeddings(head[None], state.model.relation[r["Which_Force"]][None], state.model.entity[e[tail]][None]))
        got = dict(zip(answer.names, answer.scores))
        for tail in share:
            expected = score(row, tail) + score(state.model.entity[e["Grasp_Anvil_3"]], tail) + Predictor.VOTE_WEIGHT * math.log(share[tail])
            assert got[tail] == pytest.approx(expected, abs=1e-4)


def test_unlabelled_task_instances_make_no_pairs(schema, toy):
    held_out = [x for x in toy if not (x[0] == "Lift_Mug_2" and x[1].startswith("Which_"))]
    graph, odds = _odds(schema, held_out)
    e, r = graph.entity_id, graph.relation_id
    assert odds.counts[(r["Include"], True, e["Grasp"], e["Lift"])] == [4, 5]
    assert odds.counts[(r["Instantiate_Task"], False, e["Lift"], e["Lift"])] == [4, 4]


def test_a_new_tasks_category_is_found_in_the_graph_or_in_its_description(schema, toy):
    graph, odds = _odds(schema, toy)
    e, r = graph.entity_id, graph.relation_id
    assert odds.category(e["Lift_Mug_1"]) == e["Lift"]
    new_task, new_class = graph.num_entities, graph.num_entities + 1
    known_class = [(e["Lift_Mug"], r["Instantiate_Task"], new_task)]
    assert odds.category(new_task, known_class) == e["Lift"]
    new = [(e["Grasp"], r["Specify_Task"], new_class), (new_class, r["Instantiate_Task"], new_task)]
    assert odds.category(new_task, new) == e["Grasp"]
    assert odds.category(new_task, []) is None


def test_the_fold_in_weights_each_siblings_residual_by_its_odds(schema, toy, tiny_config):
    state = train_initial(schema, toy, *tiny_config)
    predictor = Predictor(state.graph, state.model, toy)
    # a new Lift of Mug_2 through a new class: its siblings are Mug_2's Grasp (odds 37/19: 4 of 6 pairs agree,
    # backed off to a Lift's 4 of 6 with m = 5/8) and Lift (never paired: the pooled odds, 5/3)
    description = [("Lift", "Specify_Task", "Lift_Mug_New"), ("Lift_Mug_New", "Instantiate_Task", "Lift_Mug_2b"),
                   ("Lift_Mug_2b", "Include", "Mug_2")]
    weighted = predictor.fold_in(description).rows[-1]
    siblings = {k[0]: v for k, v in predictor.residuals.items()}
    e = state.graph.entity_id
    assert set(siblings) == {e["Grasp_Mug_2"], e["Lift_Mug_2"]}
    equal = Predictor(state.graph, state.model, toy)
    equal.sibling_odds = type("Even", (), {"category": predictor.sibling_odds.category, "odds": lambda *_: 1.0})()
    unweighted = equal.fold_in(description).rows[-1]
    mean = (siblings[e["Grasp_Mug_2"]] + siblings[e["Lift_Mug_2"]]) / 2
    odds_mean = (siblings[e["Grasp_Mug_2"]] * 37 / 19 + siblings[e["Lift_Mug_2"]] * 5 / 3) / (37 / 19 + 5 / 3)
    assert (weighted - unweighted).numpy() == pytest.approx(odds_mean - mean, abs=1e-5)


def test_a_new_tasks_gripper_and_force_add_its_siblings_scores_and_vote_but_its_component_does_not(schema, toy, tiny_config):
    state = train_initial(schema, toy, *tiny_config)
    predictor, graph = Predictor(state.graph, state.model, toy), state.graph
    e, r = graph.entity_id, graph.relation_id
    folded = predictor.fold_in([("Lift", "Specify_Task", "Lift_Mug_New"), ("Lift_Mug_New", "Instantiate_Task", "Lift_Mug_2b"),
                                ("Lift_Mug_2b", "Include", "Mug_2")])
    peers = {s: met.odds for s, met in folded.siblings[folded.entity_id("Lift_Mug_2b")].items()}
    assert peers == pytest.approx({e["Grasp_Mug_2"]: 37 / 19, e["Lift_Mug_2"]: 5 / 3})  # as in the test above
    assert folded.prior_mass(folded.entity_id("Lift_Mug_2b")) == 1.0
    answer = folded.predict("Lift_Mug_2b", ["Which_Gripper", "Which_Force", "Which_Component"])
    row = folded.rows[folded.new_names.index("Lift_Mug_2b")]
    with torch.no_grad():
        def score(head, relation, tail):
            return float(state.model.score_embeddings(head[None], state.model.relation[r[relation]][None], state.model.entity[e[tail]][None]))
        # Both siblings took the soft gripper at Medium (the toy's mugs all do). Each spreads its odds by what
        # that implies (test above): the Grasp's soft gripper 25/27 soft, 1/27 each other; the Lift's, never
        # paired, the pooled 7/9 and 1/9; the Grasp's Medium a Medium at 49/50, the Lift's at 9/10. The
        # Lift-on-ceramic prior (test_categories.py: soft 3/5, jaw 1/5, soft cup 1/5; Medium 3/4, Weak 1/4)
        # votes with mass 1 beside their S = 37/19 + 5/3. The task takes the mug's handle (below), where its part's
        # one peer (`app.kge.parts`), Mug_1's Lift, took the soft gripper at Medium: the toy's 3 pairs of Lifts
        # on one component class all agree, odds (3 + 1) / (0 + 1) = 4, and Mug_1's Grasp was handled like Mug_2's.
        assert answer["Which_Component"].names[0] == "Mug_Handle"
        grasp, lift, part = 37 / 19, 5 / 3, 4.0
        assert predictor.part_peers.peers(e["Lift"], e["Mug_Handle"], e["Mug_2"], {folded.entity_id("Lift_Mug_2b"), *peers}) \
            == pytest.approx({e["Lift_Mug_1"]: part})
        total = grasp + lift + part + 1
        other_grip = (grasp / 27 + lift / 9 + 1 / 5) / total
        vote = {"Which_Gripper": {"Soft_Gripper": (grasp * 25 / 27 + lift * 7 / 9 + part + 3 / 5) / total,
                                  "Parallel_Jaw_Gripper": other_grip, "Soft_Suction_Cup": other_grip},
                "Which_Force": {"Medium": (grasp * 49 / 50 + lift * 9 / 10 + part + 3 / 4) / total,
                                "Weak": (grasp / 50 + lift / 10 + 1 / 4) / total}}
        assert sum(vote["Which_Gripper"].values()) == pytest.approx(1.0)
        for relation in ("Which_Gripper", "Which_Force"):
            got = dict(zip(answer[relation].names, answer[relation].scores))
            assert set(got) == set(vote[relation])
            for tail in got:
                lent = sum(w * score(state.model.entity[s], relation, tail) for s, w in peers.items()) / sum(peers.values())
                expected = score(row, relation, tail) + lent + Predictor.VOTE_WEIGHT * math.log(vote[relation][tail])
                assert got[tail] == pytest.approx(expected, abs=1e-4)
        # the vote's relations give the softmax of their scores over the vote's temperature
        for relation in ("Which_Gripper", "Which_Force"):
            scores = answer[relation].scores
            weights = [math.exp((s - scores[0]) / Predictor.VOTE_TEMPERATURE) for s in scores]
            assert answer[relation].probabilities == pytest.approx([w / sum(weights) for w in weights])
        comp_scores = answer["Which_Component"].scores
        weights = [math.exp(s - comp_scores[0]) for s in comp_scores]
        assert answer["Which_Component"].probabilities == pytest.approx([w / sum(weights) for w in weights])
        # the component's candidates are Mug_2's own: no siblings' scores, only its category's odds (a Lift's
        # handle beat the body twice on the toy: log 3, tests/app/kge/test_categories.py)
        comp = dict(zip(answer["Which_Component"].names, answer["Which_Component"].scores))
        assert comp["Mug_Handle"] == pytest.approx(score(row, "Which_Component", "Mug_Handle") + math.log(3), abs=1e-4)
