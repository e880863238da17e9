"""A toy manipulation graph small enough to train in a second."""

from __future__ import annotations

import pytest

from app.kge.hyper import HakeConfig, TrainConfig


def toy_triples() -> list[tuple[str, str, str]]:
    out = []
    objects = {
        "Wrench_1": ("Wrench", [("Body", "Metal", "Wrench_Body")]),
        "Wrench_2": ("Wrench", [("Body", "Metal", "Wrench_Body")]),
        "Mug_1": ("Mug", [("Body", "Ceramic", "Mug_Body"), ("Handle", "Ceramic", "Mug_Handle")]),
        "Mug_2": ("Mug", [("Body", "Ceramic", "Mug_Body"), ("Handle", "Ceramic", "Mug_Handle")]),
        "Box_1": ("Box", [("Body", "Paper", "Box_Body")]),
        "Box_2": ("Box", [("Body", "Paper", "Box_Body")]),
    }
    answers = {"Wrench": ("Parallel_Jaw_Gripper", "Medium"), "Mug": ("Soft_Gripper", "Medium"), "Box": ("Soft_Suction_Cup", "Weak")}
    for obj, (cls, comps) in objects.items():
        out.append((cls, "Instantiate_Object", obj))
        for cat, mat, comp in comps:
            out += [(cat, "Specify_Component", comp), (mat, "Make", comp), (comp, "Is_Component_Of", obj)]
        for task in ("Grasp", "Lift"):
            ti, tc = f"{task}_{obj}", f"{task}_{cls}"
            grip, force = answers[cls]
            comp = comps[-1][2] if task == "Lift" else comps[0][2]
            out += [(task, "Specify_Task", tc), (tc, "Instantiate_Task", ti), (ti, "Include", obj),
                    (ti, "Which_Gripper", grip), (ti, "Which_Force", force), (ti, "Which_Component", comp)]
    return list(dict.fromkeys(out))


@pytest.fixture
def toy():
    return toy_triples()


@pytest.fixture
def tiny_config():
    return HakeConfig(dim=16), TrainConfig(steps=300, batch_size=64, negatives=8, lr=0.01, seed=3)
