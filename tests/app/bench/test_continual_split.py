"""§4.2's protocol: sessions over disjoint entity subsets, independent test triples."""

from __future__ import annotations

from app.bench.continual import PARAMETERS, split_sessions
from app.config import Settings
from app.kg.triples_io import read_triples_file


def load(path):
    return [(t.head, t.relation, t.tail) for t in read_triples_file(path)]


def test_sessions_cover_disjoint_entities_and_tests_are_not_training_triples():
    settings = Settings()
    seed, heldout = load(settings.seed_path), load(settings.heldout_path)
    train, test = split_sessions(seed, heldout, 3, seed=0)
    assert sum(map(len, train)) == len(seed)
    shared = {"Body", "Head", "Blade", "Handle", "Lid", "Ceramic", "Fabric", "Food", "Glass", "Leather", "Metal", "Paper",
              "Plastic", "Rubber", "Stone", "Wood", "Grasp", "Lift", "Open", "Pour", "Push", "Pull", "Rotate", "Squeeze",
              "Screw", "Parallel_Jaw_Gripper", "Soft_Gripper", "Hard_Suction_Cup", "Soft_Suction_Cup",
              "Electric_Screwdriver", "Weak", "Medium", "Strong"}
    defined = []
    for part in train:  # entities a session introduces (as heads of its structural triples)
        defined.append({h for h, r, t in part if r in ("Instantiate_Object", "Instantiate_Task")} |
                       {t for h, r, t in part if r in ("Instantiate_Object", "Instantiate_Task", "Specify_Task")})
    for i in range(3):
        for j in range(i + 1, 3):
            assert not (defined[i] & defined[j]) - shared
    train_all = set(seed)
    for part in test:
        params = [x for x in part if x[1] in PARAMETERS]
        assert params and not set(params) & train_all
