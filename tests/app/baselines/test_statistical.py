"""The §4.1 baselines on a toy graph with a known answer."""

from __future__ import annotations

from collections import Counter

import pytest

from app.baselines.mln import MarkovLogicNetwork
from app.baselines.statistical import DistributionRandom, NaiveBayes, RandomPrediction, TrainingSetMemory
from app.kg import views
from tests.app.kge.conftest import toy_triples


@pytest.fixture(scope="module")
def toy():
    triples = toy_triples()
    return views.task_specs(triples), views.parameters(triples)


def split(specs, labels, held):
    return [(specs[t], labels[t]) for t in sorted(labels) if t != held]


@pytest.mark.parametrize("factory", [TrainingSetMemory, NaiveBayes, MarkovLogicNetwork])
def test_learners_recover_a_rule_fully_determined_by_class_and_task(toy, factory):
    specs, labels = toy
    for held in ("Lift_Mug_2", "Grasp_Box_1", "Lift_Wrench_1"):
        model = factory().fit(split(specs, labels, held))
        got, want = model.predict(specs[held]), labels[held]
        assert got.gripper == want.gripper and got.force == want.force
        if factory is not TrainingSetMemory:  # TM ignores the task: one component per class
            assert got.component == want.component


def test_random_prediction_is_uniform_and_stays_on_the_objects_components(toy):
    specs, _ = toy
    rd = RandomPrediction(seed=1)
    draws = [rd.predict(specs["Lift_Mug_1"]) for _ in range(3000)]
    grippers = Counter(d.gripper for d in draws)
    assert len(grippers) == 5 and min(grippers.values()) > 450
    assert {d.component for d in draws} == {"Mug_Body", "Mug_Handle"}


def test_distribution_random_follows_the_training_frequencies(toy):
    specs, labels = toy
    drd = DistributionRandom(seed=2).fit([(specs[t], labels[t]) for t in labels])
    draws = Counter(drd.predict(specs["Lift_Mug_1"]).gripper for _ in range(3000))
    assert set(draws) == {"Parallel_Jaw_Gripper", "Soft_Gripper", "Soft_Suction_Cup"}  # never an unseen gripper
    assert all(900 < n < 1100 for n in draws.values())  # a third each in the toy training set
