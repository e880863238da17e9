"""Table 3 over objects held out whole: what a fold takes out of the graph, and that every held-out task is
answered through the fold-in, as a task on an object nobody has shown the robot."""

from __future__ import annotations

import pytest

from app.bench.table3 import Method, _rule, run_table3, sihake_method, without_objects
from app.kg import views
from app.kge.hyper import HakeConfig, TrainConfig
from tests.app.kge.conftest import toy_triples


def mentions(triples, name):
    return [x for x in triples if name in (x[0], x[2])]


def test_an_object_held_out_takes_its_tasks_and_what_only_it_brings():
    toy = toy_triples()
    train, tasks = without_objects(toy, {"Wrench_2"})
    assert tasks == {"Grasp_Wrench_2", "Lift_Wrench_2"}
    for gone in ("Wrench_2", "Grasp_Wrench_2", "Lift_Wrench_2"):
        assert not mentions(train, gone)
    # what Wrench_1 still uses stays: the body's class and the task classes, with their categories
    assert ("Body", "Specify_Component", "Wrench_Body") in train and ("Metal", "Make", "Wrench_Body") in train
    assert ("Grasp", "Specify_Task", "Grasp_Wrench") in train
    assert len(train) == len(toy) - len([x for x in toy if {"Wrench_2", "Grasp_Wrench_2", "Lift_Wrench_2"} & {x[0], x[2]}])
    # both mugs out: their component classes and task classes go too, and the class Mug is in no triple left
    train, tasks = without_objects(toy, {"Mug_1", "Mug_2"})
    assert len(tasks) == 4
    for gone in ("Mug_Body", "Mug_Handle", "Grasp_Mug", "Lift_Mug", "Mug"):
        assert not mentions(train, gone)
    assert mentions(train, "Wrench_Body") and mentions(train, "Grasp_Wrench")


def test_every_task_is_held_out_once_with_its_object_and_answered_through_the_fold_in(schema):
    toy = toy_triples()
    labels = views.parameters(toy)
    seen: list[set[str]] = []

    def record(train_triples, specs, truth, test):
        assert not {x[0] for x in train_triples} & test and not {x[2] for x in train_triples} & test
        seen.append(set(test))
        return _rule(train_triples, specs, truth, test)

    result = run_table3(toy, [Method("RULE", record)], k=3, seed=0, holdout="objects")
    assert result["holdout"] == "objects" and result["folds_run"] == 3
    assert sorted(t for fold in seen for t in fold) == sorted(labels)  # each task once
    for fold in seen:  # a fold holds out objects with all their tasks
        objects = {t.split("_", 1)[1] for t in fold}
        assert fold == {t for t in labels if t.split("_", 1)[1] in objects}

    # SI-HAKE on a fold that holds out Wrench_2: its tasks are not in the trained graph, so they are described
    # from their specs and folded in; Wrench_1's labelled Grasp and Lift (the same task classes) speak for them
    method = sihake_method(schema, HakeConfig(dim=16), TrainConfig(steps=300, batch_size=64, negatives=8, lr=0.01, seed=3))
    train, test = without_objects(toy, {"Wrench_2"})
    answers = method.run(train, views.task_specs(toy), labels, test)
    assert set(answers) == test
    for task in test:
        assert answers[task].gripper == "Parallel_Jaw_Gripper" and answers[task].component == "Wrench_Body"
    assert method.calibration.summary()["gripper"]["n"] == 2


def test_an_unknown_holdout_is_refused():
    with pytest.raises(ValueError, match="holdout"):
        run_table3(toy_triples(), [], holdout="planets")
