"""The part's peers (`app.kge.parts`), counted by hand on the toy graph (conftest.py) and three wooden crates:
Crate_1 is gripped with the jaw and Crate_2, a big one, with the hard suction cup, both for Grasp and Push, both
at Medium on their one part, Crate_Body; Crate_3's Grasp takes the jaw and its Push is not labelled."""

from __future__ import annotations

import pytest

from app.kge.graph import IndexedGraph
from app.kge.parts import PartPeers
from app.kge.predict import CandidateIndex, Predictor
from app.kge.siblings import SiblingOdds
from app.kge.state import train_initial

GRIPPER = {"Crate_1": "Parallel_Jaw_Gripper", "Crate_2": "Hard_Suction_Cup", "Crate_3": "Parallel_Jaw_Gripper"}


def crates() -> list[tuple[str, str, str]]:
    out = [("Body", "Specify_Component", "Crate_Body"), ("Wood", "Make", "Crate_Body")]
    for obj, gripper in GRIPPER.items():
        out += [("Crate", "Instantiate_Object", obj), ("Crate_Body", "Is_Component_Of", obj)]
        for task in ("Grasp", "Push") if obj != "Crate_3" else ("Grasp",):
            ti = f"{task}_{obj}"
            out += [(task, "Specify_Task", f"{task}_Crate"), (f"{task}_Crate", "Instantiate_Task", ti), (ti, "Include", obj),
                    (ti, "Which_Gripper", gripper), (ti, "Which_Force", "Medium"), (ti, "Which_Component", "Crate_Body")]
    return out


def _peers(schema, triples) -> tuple[IndexedGraph, PartPeers]:
    graph = IndexedGraph.build(schema, triples)
    index = CandidateIndex(graph, graph.index(triples))
    return graph, PartPeers(graph, index, SiblingOdds(graph, index.out, index.inc).category)


def test_the_odds_count_pairs_of_one_categorys_tasks_on_one_component_class(schema, toy):
    graph, parts = _peers(schema, toy + crates())
    e = graph.entity_id
    assert graph.relations[parts.part] == "Which_Component"
    assert [graph.relations[r] for r in parts.voted] == ["Which_Gripper", "Which_Force"]
    # Lifts: the wrenches' (Wrench_Body), the mugs' (Mug_Handle) and the boxes' (Box_Body) pairs agree, 3 of 3
    assert parts.pairs[e["Lift"]] == [3, 3]
    assert parts.odds(e["Lift"]) == pytest.approx((3 + 1) / (0 + 1))
    # Pushes: only the crates' one pair, which disagrees on the gripper
    assert parts.pairs[e["Push"]] == [0, 1]
    assert parts.odds(e["Push"]) == pytest.approx(1 / 2)
    # Grasps: the toy's 3 pairs agree; of the crates' 3, only Crate_1's and Crate_3's
    assert parts.pairs[e["Grasp"]] == [4, 6]
    assert parts.odds(e["Grasp"]) == pytest.approx(5 / 3)
    # a category no labelled task has: Laplace's even odds, and no peers
    assert parts.odds(None) == 1.0
    assert parts.peers(None, e["Crate_Body"], None, set()) == {}


def test_a_peer_counts_as_far_as_its_object_was_handled_like_the_new_tasks(schema, toy):
    graph, parts = _peers(schema, toy + crates())
    e = graph.entity_id
    push, body = e["Push"], e["Crate_Body"]
    assert parts.handled(e["Crate_3"]) == {e["Grasp"]: ((e["Parallel_Jaw_Gripper"],), (e["Medium"],))}
    # a Push on Crate_3: Crate_1's Grasp took the jaw like Crate_3's (share 1), Crate_2's the cup (share 0)
    assert parts.peers(push, body, e["Crate_3"], set()) == pytest.approx({e["Push_Crate_1"]: 1 / 2, e["Push_Crate_2"]: 0.0})
    # on an object nobody has labelled a task of, every peer keeps its odds whole
    assert parts.peers(push, body, None, set()) == pytest.approx({e["Push_Crate_1"]: 1 / 2, e["Push_Crate_2"]: 1 / 2})
    # a Grasp on Crate_2 compares the objects' other categories, here their Pushes: Crate_1's took the jaw where
    # Crate_2's took the cup (share 0); Crate_3 has no other labelled category to compare (its odds whole)
    assert parts.peers(e["Grasp"], body, e["Crate_2"], {e["Grasp_Crate_2"]}) \
        == pytest.approx({e["Grasp_Crate_1"]: 0.0, e["Grasp_Crate_3"]: 5 / 3})
    # those in `exclude` (the new task's siblings, which vote already) are left out
    assert parts.peers(push, body, None, {e["Push_Crate_1"]}) == pytest.approx({e["Push_Crate_2"]: 1 / 2})


def test_the_peers_vote_in_a_fold_in_only_for_a_component_class_the_model_knows(schema, toy, tiny_config):
    triples = toy + crates()
    state = train_initial(schema, triples, *tiny_config)

    # a crate of a class never shown (no class-mates to place it near, so its category's prior and the vote
    # speak, `FoldedIn.prior_mass`), whose part is the crates' or a new one
    def new_crate(part: str) -> list[tuple[str, str, str]]:
        return [("Big_Crate", "Instantiate_Object", "Crate_9"), ("Body", "Specify_Component", part), ("Wood", "Make", part),
                (part, "Is_Component_Of", "Crate_9"), ("Push", "Specify_Task", "Push_Big_Crate"),
                ("Push_Big_Crate", "Instantiate_Task", "Push_Crate_9"), ("Push_Crate_9", "Include", "Crate_9")]

    def gripper_scores(predictor: Predictor, part: str) -> dict[str, float]:
        answer = predictor.fold_in(new_crate(part)).predict("Push_Crate_9", ["Which_Gripper", "Which_Component"])
        assert answer["Which_Component"].names == [part]
        return dict(zip(answer["Which_Gripper"].names, answer["Which_Gripper"].scores))

    with_peers, without = Predictor(state.graph, state.model, triples), Predictor(state.graph, state.model, triples)
    without.part_peers.on_part.clear()
    # on the crates' known part, Crate_1's and Crate_2's Pushes vote for the jaw and the cup
    known, alone = gripper_scores(with_peers, "Crate_Body"), gripper_scores(without, "Crate_Body")
    assert known["Parallel_Jaw_Gripper"] - alone["Parallel_Jaw_Gripper"] > 0
    assert known["Hard_Suction_Cup"] - alone["Hard_Suction_Cup"] > 0
    assert known["Soft_Gripper"] - alone["Soft_Gripper"] < 0
    # a part the model has never seen has no peers: the answers are the same
    assert gripper_scores(with_peers, "Crate_Body_New") == pytest.approx(gripper_scores(without, "Crate_Body_New"))
    # the component need not be asked for: the answer is the same, and only what was asked is returned
    only = with_peers.fold_in(new_crate("Crate_Body")).predict("Push_Crate_9", ["Which_Gripper"])
    assert list(only) == ["Which_Gripper"]
    assert dict(zip(only["Which_Gripper"].names, only["Which_Gripper"].scores)) == pytest.approx(known)


def test_the_peers_speak_for_a_task_with_no_labelled_sibling_whose_class_mates_are_labelled(schema, toy, tiny_config):
    triples = toy + crates()
    state = train_initial(schema, triples, *tiny_config)
    # a new crate of the crates' own class, pushed under a task class nobody labelled: no sibling, and its
    # class-mates labelled, so the category prior had no say (`FoldedIn.prior_mass` 0) and nothing voted
    new = [("Crate", "Instantiate_Object", "Crate_8"), ("Crate_Body", "Is_Component_Of", "Crate_8"),
           ("Push", "Specify_Task", "Push_Crate_Side"), ("Push_Crate_Side", "Instantiate_Task", "Push_Crate_8"),
           ("Push_Crate_8", "Include", "Crate_8")]
    with_peers, without = Predictor(state.graph, state.model, triples), Predictor(state.graph, state.model, triples)
    without.part_peers.on_part.clear()
    folded = with_peers.fold_in(new)
    head = folded.entity_id("Push_Crate_8")
    assert folded.siblings[head] == {} and folded.prior_mass(head) == 0.0

    def gripper(predictor: Predictor) -> dict[str, float]:
        answer = predictor.fold_in(new).predict("Push_Crate_8", ["Which_Gripper"])["Which_Gripper"]
        return dict(zip(answer.names, answer.scores))

    voted, silent = gripper(with_peers), gripper(without)
    # without peers the scores are the model's alone; with them, Crate_1's and Crate_2's Pushes (odds 1/2 each,
    # whole: Crate_8 has no labelled task) vote for the jaw and the cup, with the prior at mass 1 beside them
    vote = Predictor.VOTE_WEIGHT
    lift = {g: voted[g] - silent[g] for g in voted}
    assert lift["Parallel_Jaw_Gripper"] > lift["Soft_Gripper"] + vote * 0.5
    assert lift["Hard_Suction_Cup"] > lift["Soft_Gripper"] + vote * 0.5
