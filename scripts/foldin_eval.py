"""Fold-in quality on the §4.3 suite: agreement of the service's fold-in predictions with the expert.

Trains the default model on the seed graph once (cached under /tmp), then answers every suite task through
the same path as `PredictionService.for_description` (describe → fold_in → predict) and reports agreement
per row, split by known / unknown object, plus fold-in latency.

    OMP_NUM_THREADS=1 PYTHONPATH=. python scripts/foldin_eval.py [--set suite|dev] [--train-seed N]
        [--fold '{"steps": 10}' | --fold '[{...}, {...}]'] [--repeat 3] [--show-wrong] [--json out.json]

`--set dev`: the held-out task instances (irmkg_heldout.tsv, objects in the seed) that are not in the suite,
a second check that does not tune on the suite. `--fold`: keyword arguments for `Predictor.fold_in`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch

from app.baselines.rule_report import task_spec
from app.config import get_settings
from app.kg import views
from app.kg.describe import task_triples
from app.kg.schema import load_schema
from app.kg.triples_io import read_triples_file
from app.kge.model import HakeConfig
from app.kge.predict import Predictor
from app.kge.state import ModelState, train_initial
from app.kge.train import TrainConfig
from app.models.serving import Facts

SUITE = Path(__file__).resolve().parents[1] / "sim_worker" / "suites" / "paper_table4.json"
ROWS = ("gripper", "force", "component", "all")


def load_state(cache: Path, steps: int, dim: int, train_seed: int = 0):
    settings = get_settings()
    schema = load_schema(settings.schema_path)
    seed = [(t.head, t.relation, t.tail) for t in read_triples_file(settings.seed_path)]
    if cache.exists():
        state = ModelState.load(cache, schema)
    else:
        t0 = time.perf_counter()
        state = train_initial(schema, seed, HakeConfig(dim=dim), TrainConfig(steps=steps, seed=train_seed))
        print(f"trained in {time.perf_counter() - t0:.0f} s -> {cache}")
        state.save(cache)
    return schema, seed, state


def heldout_items(exclude: set[str]) -> list[dict]:
    """The held-out task instances (expert answers, objects in the seed) not in `exclude`, as suite items
    with their description triples."""
    settings = get_settings()
    rows = [(t.head, t.relation, t.tail) for t in read_triples_file(settings.heldout_path)]
    keys = {"Which_Gripper": "gripper", "Which_Force": "force", "Which_Component": "component"}
    tasks: dict[str, dict] = {}
    for h, r, t in rows:
        if r == "Include":
            tasks.setdefault(h, {})["object"] = t
    items = []
    for name in sorted(tasks):
        if name in exclude:
            continue
        expert = {keys[r]: t for h, r, t in rows if h == name and r in keys}
        cls = next(h for h, r, t in rows if r == "Instantiate_Task" and t == name)
        desc = [x for x in rows if x[1] == "Specify_Task" and x[2] == cls] + \
               [x for x in rows if x[1] in ("Instantiate_Task", "Include") and name in (x[0], x[2])]
        items.append({"task_instance": name, "object_in_seed": True, "expert": expert, "triples": desc})
    return items


def evaluate(state: ModelState, suite: dict, fold_kwargs: dict | None = None, repeat_latency: int = 1) -> dict:
    fold_kwargs = fold_kwargs or {}
    predictor = Predictor(state.graph, state.model, state.triples)
    facts = Facts.of(state.triples)
    known = state.graph.entity_id
    before = state.model.entity.detach().clone()
    hits = {k: {r: 0 for r in ROWS} for k in ("known", "unknown", "total")}
    count = {"known": 0, "unknown": 0, "total": 0}
    ms = {"known": [], "unknown": []}
    wrong = []
    for item in suite["tasks"]:
        if "triples" in item:  # a held-out task: its description as the graph stores it
            name = item["task_instance"]
            new = [x for x in item["triples"] if x[0] not in known or x[2] not in known]
        else:
            spec = task_spec(item)
            spec = type(spec)(spec.task, spec.object, None)  # as a job: the name comes from the description
            name, _, new = task_triples(spec, is_known=lambda n: n in known,
                                        component_class_for=lambda *key: facts.components.get(key))
        kind = "known" if item["object_in_seed"] else "unknown"
        t = []
        for _ in range(repeat_latency):
            t0 = time.perf_counter()
            folded = predictor.fold_in(new, **fold_kwargs) if new else None
            ans = (folded or predictor).predict(name, views.PARAMETER_RELATIONS)
            t.append((time.perf_counter() - t0) * 1000)
        ms[kind].append(min(t))
        got = [ans[r].names[0] if ans[r].names else "" for r in views.PARAMETER_RELATIONS]
        want = [item["expert"][k] for k in ("gripper", "force", "component")]
        ok = [g == w for g, w in zip(got, want)]
        ok.append(all(ok))
        if not ok[-1]:
            wrong.append((name, kind, got, want))
        for k in (kind, "total"):
            count[k] += 1
            for r, v in zip(ROWS, ok):
                hits[k][r] += v
    assert torch.equal(before, state.model.entity), "fold-in changed the model"
    out = {k: {r: round(hits[k][r] / count[k], 3) for r in ROWS} | {"n": count[k]} for k in hits if count[k]}
    out["latency_ms_p50"] = {k: round(statistics.median(v), 1) for k, v in ms.items() if v}
    out["wrong"] = wrong
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", type=Path, default=Path("/tmp/foldin_state_d100_s3000.pt"))
    ap.add_argument("--train-steps", type=int, default=3000)
    ap.add_argument("--dim", type=int, default=100)
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--fold", type=str, default="{}", help="JSON kwargs for fold_in")
    ap.add_argument("--set", choices=("suite", "dev"), default="suite")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--show-wrong", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cache = args.cache
    if args.train_seed:
        cache = cache.with_name(cache.stem + f"_seed{args.train_seed}.pt")
    _, _, state = load_state(cache, args.train_steps, args.dim, args.train_seed)
    suite = json.loads(SUITE.read_text())
    if args.set == "dev":  # held-out tasks that are not in the suite
        suite = {"tasks": heldout_items({t["task_instance"] for t in suite["tasks"]})}
    configs = json.loads(args.fold)
    for config in configs if isinstance(configs, list) else [configs]:
        res = evaluate(state, suite, config, args.repeat)
        print(json.dumps(config))
        for k in ("known", "unknown", "total"):
            if k in res:
                print(f"  {k:8} n={res[k]['n']:4} " + " ".join(f"{r}={res[k][r]:.3f}" for r in ROWS))
        print("  fold-in latency p50 ms:", res["latency_ms_p50"], flush=True)
    if args.show_wrong:
        for w in res["wrong"]:
            print(*w)
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
