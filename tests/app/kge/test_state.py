"""Training, determinism, artifacts, prediction and fold-in, on the toy graph."""

from __future__ import annotations

import pytest
import torch

from app.errors import IrmkgError
from app.kge.functional import hake_distance_parts
from app.kge.hyper import TrainConfig
from app.kge.predict import Predictor, Query
from app.kge.state import ModelState, continue_session, train_initial
from app.kge.si import SynapticIntelligence
from app.kge.train import DivergedError

PARAMS = ("Which_Gripper", "Which_Force", "Which_Component")


def test_training_is_deterministic_under_a_seed(schema, toy, tiny_config):
    a = train_initial(schema, toy, *tiny_config)
    b = train_initial(schema, toy, *tiny_config)
    assert torch.equal(a.model.entity, b.model.entity) and a.loss_curve == b.loss_curve


def test_training_fits_the_toy_graph_and_the_component_is_one_of_the_objects(schema, toy, tiny_config):
    state = train_initial(schema, toy, *tiny_config)
    answer = Predictor(state.graph, state.model, toy).predict("Lift_Mug_1", PARAMS)
    assert answer["Which_Gripper"].names[0] == "Soft_Gripper"
    assert sorted(answer["Which_Component"].names) == ["Mug_Body", "Mug_Handle"]
    assert sum(answer["Which_Gripper"].probabilities) == pytest.approx(1.0)
    assert len(answer["Which_Gripper"].names) == 3  # the grippers the graph knows


def test_artifact_round_trip_is_exact(schema, toy, tiny_config, tmp_path):
    state = train_initial(schema, toy, *tiny_config)
    state.save(tmp_path / "m.pt")
    assert not list(tmp_path.glob("*.tmp"))
    loaded = ModelState.load(tmp_path / "m.pt", schema)
    assert loaded.graph.entities == state.graph.entities and loaded.graph_sha256 == state.graph_sha256
    for (n, p), (_, q) in zip(state.model.named_parameters(), loaded.model.named_parameters()):
        assert torch.equal(p, q), n
    assert torch.equal(loaded.si.omega["entity"], state.si.omega["entity"])
    assert loaded.hake == state.hake and loaded.training == state.training
    with pytest.raises(IrmkgError, match="unreadable"):
        ModelState.from_bytes(b"not a model", schema)


def test_a_continual_session_grows_the_model_and_leaves_the_previous_version_alone(schema, toy, tiny_config):
    first_part = [t for t in toy if "Box" not in t[0] + t[2]]
    second_part = [t for t in toy if t not in first_part]
    first = train_initial(schema, first_part, *tiny_config)
    snapshot = first.model.entity.detach().clone()
    second = continue_session(first, second_part)
    assert second.graph.num_entities > first.graph.num_entities
    assert torch.equal(first.model.entity, snapshot)
    assert second.sessions == 2 and set(second.triples) == set(toy)
    new_rows = second.si.omega["entity"].shape[0]
    assert new_rows == second.graph.num_entities


def test_a_session_ends_the_same_whether_si_copies_the_batchs_rows_or_the_whole_table(schema, toy, tiny_config, monkeypatch):
    # The trainer names the entity rows a batch scores, so SI copies and updates only those; a row outside
    # them has a loss gradient of exactly 0. Told nothing, SI works on every row: the result must be identical.
    first_part = [t for t in toy if "Box" not in t[0] + t[2]]
    first = train_initial(schema, first_part, *tiny_config)
    second_part = [t for t in toy if t not in first_part]
    by_rows = continue_session(first, second_part)
    dense = SynapticIntelligence.add_penalty_gradient
    monkeypatch.setattr(SynapticIntelligence, "add_penalty_gradient", lambda self, rows=None, **kw: dense(self, None, **kw))
    whole = continue_session(first, second_part)
    for (name, p), q in zip(by_rows.model.named_parameters(), whole.model.parameters()):
        assert torch.equal(p, q), name
    for name in whole.si.omega:
        assert torch.equal(by_rows.si.omega[name], whole.si.omega[name]), name
        assert torch.equal(by_rows.si.anchor[name], whole.si.anchor[name]), name
    assert by_rows.si.omega["entity"].count_nonzero() > 0
    assert by_rows.loss_curve == whole.loss_curve


def test_a_diverging_run_fails_cleanly(schema, toy, tiny_config):
    hake, _ = tiny_config
    with pytest.raises(DivergedError):
        train_initial(schema, toy, hake, TrainConfig(steps=50, lr=1e30, batch_size=64, negatives=8))


def test_fold_in_predicts_an_unseen_object_and_changes_no_existing_embedding(schema, toy, tiny_config):
    state = train_initial(schema, toy, *tiny_config)
    before = {n: p.detach().clone() for n, p in state.model.named_parameters()}
    predictor = Predictor(state.graph, state.model, toy)
    new = [("Mug", "Instantiate_Object", "Mug_9"), ("Mug_Body", "Is_Component_Of", "Mug_9"),
           ("Mug_Handle", "Is_Component_Of", "Mug_9"), ("Lift_Mug", "Instantiate_Task", "Lift_Mug_9"),
           ("Lift_Mug_9", "Include", "Mug_9")]
    folded = predictor.fold_in(new)
    answer = folded.predict("Lift_Mug_9", PARAMS)
    assert answer["Which_Gripper"].names[0] == "Soft_Gripper"
    assert sorted(answer["Which_Component"].names) == ["Mug_Body", "Mug_Handle"]
    for n, p in state.model.named_parameters():
        assert torch.equal(p, before[n]), n
    assert folded.new_names == ["Mug_9", "Lift_Mug_9"]
    assert torch.equal(folded.rows, predictor.fold_in(new).rows)  # deterministic


def test_a_single_description_triple_is_solved_exactly(schema, toy, tiny_config):
    state = train_initial(schema, toy, *tiny_config)
    model, graph = state.model, state.graph
    folded = Predictor(graph, model, toy).fold_in([("Mug", "Instantiate_Object", "Mug_9")])
    head = model.entity.detach()[graph.entity_id["Mug"]]
    rel = model.relation.detach()[graph.relation_id["Instantiate_Object"]]
    phase, modulus = hake_distance_parts(head[None, None], rel[None, None], folded.rows[0][None, None],
                                         embedding_range=model.config.embedding_range, use_bias=model.config.use_bias)
    assert float(phase) < 1e-4 and float(modulus) < 1e-4


def test_a_task_the_graph_holds_without_parameters_is_answered_like_a_new_one(schema, toy, tiny_config):
    # Lift_Mug_2 stays in the graph by its description only (class, object): its parameters are held out.
    held_out = [x for x in toy if not (x[0] == "Lift_Mug_2" and x[1].startswith("Which_"))]
    state = train_initial(schema, held_out, *tiny_config)
    predictor = Predictor(state.graph, state.model, held_out)
    assert not predictor.labelled(state.graph.entity_id["Lift_Mug_2"])
    assert predictor.labelled(state.graph.entity_id["Lift_Mug_1"])
    answer = predictor.predict("Lift_Mug_2", PARAMS)
    as_new = predictor.fold_in([("Lift_Mug", "Instantiate_Task", "Lift_Mug_X"), ("Lift_Mug_X", "Include", "Mug_2")])
    expected = as_new.predict("Lift_Mug_X", PARAMS)
    for r in PARAMS:
        assert answer[r].names == expected[r].names
        assert answer[r].scores == pytest.approx(expected[r].scores)
    assert answer["Which_Gripper"].names[0] == "Soft_Gripper"
    # a labelled task is still ranked from its trained row
    trained = predictor.rank(state.graph.entity_id["Lift_Mug_1"], [Query("Which_Gripper", predictor.index.candidates(
        state.graph.entity_id["Lift_Mug_1"], "Which_Gripper"), [])], state.model.entity.detach(), state.graph.entities)
    assert predictor.predict("Lift_Mug_1", ["Which_Gripper"])["Which_Gripper"].scores == trained["Which_Gripper"].scores
