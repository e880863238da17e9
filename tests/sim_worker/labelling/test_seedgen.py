"""The seed graph and the §4.3 suite: reproducible byte for byte, and shaped like the paper's."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from app.config import Settings
from sim_worker.labelling import seedgen


@pytest.fixture(scope="module")
def build():
    return seedgen.build()


def test_regeneration_is_byte_for_byte_the_committed_files(build):
    again = seedgen.build()
    assert build.seed_tsv() == again.seed_tsv() and build.suite_json() == again.suite_json()
    assert Settings().seed_path.read_text(encoding="utf-8") == build.seed_tsv()
    assert seedgen.SUITE_PATH.read_text(encoding="utf-8") == build.suite_json()
    assert Settings().heldout_path.read_text(encoding="utf-8") == build.heldout_tsv()


def test_heldout_tasks_are_independent_of_the_seed(build):
    seed_tasks = {t.name for t in build.seed_tasks}
    assert build.heldout and not seed_tasks & {t.name for t in build.heldout}


def test_the_suite_has_the_papers_counts_objects_and_classes(build):
    assert Counter(t.task for t in build.suite) == seedgen.SUITE_COUNTS
    assert len(build.suite) == 158
    assert len({t.obj.name for t in build.suite}) == 46
    assert len({t.obj.object_class for t in build.suite}) == 39
    suite = json.loads(build.suite_json())
    assert suite["tasks"][0]["expert"].keys() == {"gripper", "force", "component"}


def test_no_suite_task_is_in_the_seed_and_some_suite_objects_are_unknown_to_the_graph(build):
    heads = {h for h, _, _ in build.seed_triples}
    assert not {t.name for t in build.suite} & heads
    unseen = {t.obj.name for t in build.suite if not t.obj.in_seed}
    assert {"Wire_Stripper_1", "Thread_Locker_Glue_1"} <= unseen
    entities = {n for h, _, t in build.seed_triples for n in (h, t)}
    assert not unseen & entities


def test_labels_depend_on_the_instance_not_only_on_class_and_task(build):
    by_class_task: dict[tuple[str, str], set[tuple[str, str, str]]] = {}
    for t in build.seed_tasks:
        key = (t.obj.object_class, t.task)
        by_class_task.setdefault(key, set()).add((t.expert.gripper, t.expert.force, t.expert.component.split("_")[-1]))
    varied = [k for k, answers in by_class_task.items() if len({a[:2] for a in answers}) > 1]
    assert len(varied) >= 10, varied


def test_the_graph_carries_semantics_only(build):
    relations = {r for _, r, _ in build.seed_triples}
    assert relations == {
        "Instantiate_Object", "Specify_Component", "Is_Component_Of", "Make", "Specify_Task",
        "Instantiate_Task", "Include", "Which_Gripper", "Which_Force", "Which_Component",
    }
