"""`irmkg bench ...`: the benchmark commands (progress bars on stderr, tables and JSON on stdout/file)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from app.config import get_settings
from app.kg.schema import load_schema
from app.kg.triples_io import read_triples_file
from app.kge.hyper import HakeConfig, TrainConfig

bench_cli = typer.Typer(help="Benchmarks: the paper's Table 3 and §4.2, speed.", no_args_is_help=True)
out = Console()
err = Console(stderr=True)


def _bar() -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                    TextColumn("loss {task.fields[loss]}"), TimeElapsedColumn(), TimeRemainingColumn(), console=err)


def _data():
    settings = get_settings()
    schema = load_schema(settings.schema_path)
    seed = [(t.head, t.relation, t.tail) for t in read_triples_file(settings.seed_path)]
    heldout = [(t.head, t.relation, t.tail) for t in read_triples_file(settings.heldout_path)]
    return schema, seed, heldout


def _write(data: dict, path: Path | None) -> None:
    import torch  # here, not at the top: every `irmkg` command loads this module, and most never need torch

    data = {**data, "machine": {"torch_threads": torch.get_num_threads(), "when": time.strftime("%Y-%m-%dT%H:%M:%S")}}
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=2) + "\n")
        err.print(f"wrote {path}")


def _measures(title: str, result: dict) -> None:
    table = Table(title=title)
    table.add_column("measure")
    table.add_column("value", justify="right")
    for k, v in result.items():
        if isinstance(v, dict):
            continue
        table.add_row(k, f"{v:.2f}" if isinstance(v, float) else str(v))
    out.print(table)


JsonOpt = Annotated[Path | None, typer.Option("--json", help="Write the results as JSON to this file.")]
DimOpt = Annotated[int, typer.Option(help="Embedding dimension d per part.")]
StepsOpt = Annotated[int, typer.Option(help="Training steps per session.")]


@bench_cli.command("table3")
def table3(
    folds: Annotated[int, typer.Option(help="Cross-validation folds.")] = 10,
    json_path: JsonOpt = None,
    dim: DimOpt = HakeConfig.dim,
    steps: StepsOpt = TrainConfig.steps,
    lr: Annotated[float, typer.Option(help="SI-HAKE's learning rate (Adam).")] = TrainConfig.lr,
    seed: int = 0,
    peers: Annotated[bool, typer.Option(help="Also PyKEEN's TransE, RotatE, DistMult, ComplEx (bench extra).")] = True,
    only: Annotated[int | None, typer.Option(help="Run only the first ONLY folds (of --folds).")] = None,
    sihake: Annotated[bool, typer.Option(help="Include SI-HAKE and the paper's baselines.")] = True,
    holdout: Annotated[str, typer.Option(help="What a fold holds out: 'tasks' (the paper's: a tenth of the task "
                                              "instances' parameters) or 'objects' (a tenth of the object instances, "
                                              "whole: tasks on objects the graph has never seen).")] = "tasks",
) -> None:
    """Table 3: k-fold cross-validation of SI-HAKE and every baseline on the seed graph."""
    from app.bench.table3 import HOLDOUTS, PAPER, ROWS, baseline_methods, peer_methods, run_table3, sihake_method

    if holdout not in HOLDOUTS:
        raise typer.BadParameter(f"must be one of {', '.join(HOLDOUTS)}", param_hint="--holdout")
    if holdout == "objects" and peers:
        err.print("the PyKEEN peers cannot answer for entities they were not trained on: left out with --holdout objects")
        peers = False
    schema, triples, _ = _data()
    with _bar() as bar:
        task = bar.add_task("SI-HAKE training", total=steps, loss="—", visible=sihake)
        fold_task = bar.add_task("folds", total=only or folds, loss="")

        def on_step(p):
            bar.update(task, completed=p.step, loss=f"{p.loss:.4f}")

        def on_fold(name, i, result):
            if name == methods[-1].name:
                bar.update(fold_task, completed=i + 1)
                bar.update(task, completed=0)

        hake, training = HakeConfig(dim=dim), TrainConfig(steps=steps, lr=lr, seed=seed)
        methods = [*([sihake_method(schema, hake, training, on_step),
                      *baseline_methods()] if sihake else []), *(peer_methods(schema, seed) if peers else [])]
        if not methods:
            err.print("nothing to run: --no-sihake leaves only the PyKEEN peers, and "
                      + ("--no-peers leaves those out too" if not peers else "the bench extra that brings them is not installed"))
            raise typer.Exit(2)
        result = run_table3(triples, methods, k=folds, seed=seed, holdout=holdout, on_fold=on_fold,
                            only_folds=range(only) if only else None)
    if sihake:
        result["sihake_config"] = {"hake": hake.to_dict(), "train": training.to_dict()}
    title = f"Table 3: prediction success, {folds}-fold cross-validation"
    if holdout == "objects":
        title += " over objects held out whole (tasks on objects the graph has never seen)"
    if only:
        title += f" (first {only} folds)"
    paper_figures = PAPER if holdout == "tasks" else {}  # the paper's are for held-out tasks on known objects
    table = Table(title=title + " — mean ± std over folds" + ("; the paper's figure in brackets" if paper_figures else ""))
    table.add_column("method")
    for row in ROWS:
        table.add_column(row, justify="right")
    for name, res in result["methods"].items():
        paper = paper_figures.get(name, {})
        cells = [f"{res[r]:.3f} ± {res['std'][r]:.3f}" + (f" [{paper[r]:.3f}]" if r in paper else "") for r in ROWS]
        table.add_row(name, *cells)
    out.print(table)
    if result["headroom"]:
        _print_headroom(result["headroom"], ROWS)
    for name, res in result["methods"].items():
        if "calibration" in res:
            _print_calibration(res["calibration"], f"{name}'s probabilities on the held-out tasks")
    _write(result, json_path)


def _print_headroom(headroom: dict, rows) -> None:
    together = " · ".join(f"{row} {headroom['any_right'][row]:.3f}" for row in rows)
    out.print(f"[bold]Right by at least one of {', '.join(headroom['methods'])}[/bold] (RD and DRD guess: left out): "
              f"{together}")
    for row in rows[:3]:
        missed = headroom["none_right"][row]
        if missed:
            more = f" and {len(missed) - 12} more (all in the JSON)" if len(missed) > 12 else ""
            out.print(f"  {row}: no method right on {len(missed)} tasks: {', '.join(missed[:12])}{more}")


def _print_calibration(summary: dict, title: str) -> None:
    """Per row: accuracy beside the mean probability, log loss, ECE and a threshold's catch (`app.bench.calibration`)."""
    from app.bench.calibration import FLAG_BELOW

    table = Table(title=title)
    for col in ("row", "accuracy", "mean p", "log loss", "ECE", f"p < {FLAG_BELOW}: share", "wrong caught"):
        table.add_column(col, justify="left" if col == "row" else "right")
    for row, c in summary.items():
        table.add_row(row, f"{c['accuracy']:.3f}", f"{c['mean_probability']:.3f}", f"{c['log_loss']:.3f}", f"{c['ece']:.3f}",
                      f"{c['flagged_share']:.3f}", f"{c['wrong_flagged']} of {c['wrong']}")
    out.print(table)


@bench_cli.command("continual")
def continual(json_path: JsonOpt = None, dim: DimOpt = HakeConfig.dim, steps: StepsOpt = TrainConfig.steps, seed: int = 0) -> None:
    """§4.2: three continual sessions, SI-HAKE against HAKE (λ = 0): ACC, FWT, BWT, REM."""
    from app.bench.continual import PAPER, run_continual

    schema, triples, heldout = _data()
    with _bar() as bar:
        tasks: dict[str, list] = {}  # method → [bar id, steps of finished sessions]

        def on_step(method, p):
            if method not in tasks:
                tasks[method] = [bar.add_task(f"{method}: 3 sessions", total=3 * steps, loss="—"), 0]
            bar_id, done = tasks[method]
            bar.update(bar_id, completed=done + p.step, loss=f"{p.loss:.4f}")
            if p.step == p.steps:
                tasks[method][1] += p.steps

        result = run_continual(schema, triples, heldout, HakeConfig(dim=dim), TrainConfig(steps=steps, seed=seed),
                               seed=seed, progress=on_step)
    keys = ["ACC_S2_D2", "ACC_S3_D3", "ACC_S3_D2", "FWT_S3", "BWT_S3", "REM_S3"]
    table = Table(title="§4.2 continual learning (paper in brackets)")
    table.add_column("method")
    for k in keys:
        table.add_column(k, justify="right")
    for method in ("SI-HAKE", "HAKE"):
        table.add_row(method, *(f"{result[method][k]:.3f} [{PAPER[method][k]:.3f}]" for k in keys))
    out.print(table)
    _write(result, json_path)


@bench_cli.command("speed")
def speed(json_path: JsonOpt = None, dim: DimOpt = HakeConfig.dim, steps: StepsOpt = TrainConfig.steps, seed: int = 0) -> None:
    """Training time, a continual session's time, prediction latency (known, folded-in), peak memory."""
    from app.bench.speed import run_speed

    schema, triples, heldout = _data()
    with _bar() as bar:
        tasks = {}

        def on_step(kind, p):
            if kind not in tasks:
                tasks[kind] = bar.add_task(kind, total=p.steps, loss="—")
            bar.update(tasks[kind], completed=p.step, loss=f"{p.loss:.4f}")

        result = run_speed(schema, triples, heldout, HakeConfig(dim=dim), TrainConfig(steps=steps, seed=seed),
                           seed=seed, progress=on_step)
    _measures("speed (in-process, 2-core CPU)", result)
    _write(result, json_path)


@bench_cli.command("foldin")
def foldin(json_path: JsonOpt = None, dim: DimOpt = HakeConfig.dim, steps: StepsOpt = TrainConfig.steps, seed: int = 0,
           task_set: Annotated[str, typer.Option("--set", help="suite: the §4.3 robot-test suite; dev: held-out "
                                                 "task instances not in the suite.")] = "suite") -> None:
    """Fold-in quality: train on the seed, answer every task of the set through fold-in, compare with the
    expert (per row, known vs unknown objects) and time the fold-ins."""
    from app.bench.foldin import ROWS, evaluate, heldout_items
    from app.kge.state import train_initial
    from sim_worker.evaluate import SUITES

    if task_set not in ("suite", "dev"):
        raise typer.BadParameter("--set is suite or dev")
    schema, triples, heldout = _data()
    suite = json.loads(SUITES["paper-table4"].read_text(encoding="utf-8"))["tasks"]
    items = suite if task_set == "suite" else heldout_items(heldout, {t["task_instance"] for t in suite})
    with _bar() as bar:
        train = bar.add_task("training on the seed", total=steps, loss="—")
        state = train_initial(schema, triples, HakeConfig(dim=dim), TrainConfig(steps=steps, seed=seed),
                              progress=lambda p: bar.update(train, completed=p.step, loss=f"{p.loss:.4f}"))
        folding = bar.add_task(f"fold-in over the {task_set} set", total=len(items), loss="")
        result = evaluate(state, items, progress=lambda i, n: bar.update(folding, completed=i))
    table = Table(title=f"fold-in agreement with the expert ({task_set} set)")
    for col in ("tasks", "n", *ROWS, "fold-in ms p50"):
        table.add_column(col, justify="right" if col != "tasks" else "left")
    for kind in ("known_object", "unknown_object", "total"):
        if kind in result:
            r = result[kind]
            ms = result["foldin_ms_p50"].get(kind)
            table.add_row(kind, str(r["n"]), *(f"{r[row]:.3f}" for row in ROWS), f"{ms:.1f}" if ms is not None else "")
    out.print(table)
    _print_calibration(result["calibration"], f"the probabilities on the {task_set} set")
    _write({"set": task_set, "seed": seed, **result}, json_path)


@bench_cli.command("http")
def http(json_path: JsonOpt = None, concurrency: int = 32, seconds: float = 15.0,
         rate: Annotated[float, typer.Option(help="Paced phase: known-task predictions per second in all.")] = 160.0,
         foldin_rate: Annotated[float, typer.Option(help="Paced phase: fold-in predictions per second in all.")] = 8.0,
         workers: Annotated[int, typer.Option(min=1, help="API worker processes of the server.")] = 1) -> None:
    """Against a real uvicorn server on loopback: known-task predictions vs a trivial JSON endpoint
    (same server, same client, same run), p50/p99 at CONCURRENCY clients back to back (saturation) and at a
    set pace (RATE, FOLDIN_RATE requests/s in all), for known tasks and for fold-ins of unseen objects."""
    from app.bench.http import run_http

    err.print(f"starting a server ({workers} worker(s)) and measuring 5 phases of {seconds:.0f} s at {concurrency} clients …")
    result = run_http(concurrency=concurrency, seconds=seconds, rate=rate, foldin_rate=foldin_rate, workers=workers)
    _measures(f"HTTP on loopback, {concurrency} concurrent clients back to back", result)
    for kind, p in result["paced"].items():
        typer.echo(f"paced {kind:<15} offered {p['offered_rps']:g} req/s: {p['rps']:.1f} req/s, {p['errors']} errors, "
                   f"p50 {p['p50_ms']:.1f} ms, p99 {p['p99_ms']:.1f} ms")
    _write(result, json_path)


@bench_cli.command("load")
def load(json_path: JsonOpt = None, clients: int = 200, seconds: float = 60.0,
         workers: Annotated[int, typer.Option(min=1, help="API worker processes of the server.")] = 1) -> None:
    """CLIENTS concurrent clients on loopback mixing predictions, job submissions and reads for SECONDS,
    idle and then while a learning session trains and two sim workers run; throughput, errors, p50/p99."""
    from app.bench.load import run_load

    result = run_load(clients=clients, seconds=seconds, workers=workers, progress=lambda m: err.print(m))
    for phase in ("idle", "busy"):
        p = result[phase]
        typer.echo(f"{phase}: {p['rps']} req/s, {p['errors']} errors, p50 {p['p50_ms']} ms, p99 {p['p99_ms']} ms")
        for kind, k in p["kinds"].items():
            typer.echo(f"  {kind:<15} {k['rps']:>7} req/s  errors {k['errors']:>4}  p50 {k['p50_ms']:>8} ms  p99 {k['p99_ms']:>8} ms")
    typer.echo(f"learning session after the busy phase: {result['session_status_after']} "
               f"(progress {result['session_progress_after']:.2f}); jobs executed: {result['jobs_executed_during_busy_phase']}")
    _write(result, json_path)


@bench_cli.command("dashboard")
def dashboard(json_path: JsonOpt = None,
              jobs: Annotated[int, typer.Option(min=1, help="Jobs in the synthetic history (one a minute).")] = 50_000,
              tags: Annotated[int, typer.Option(min=1, help="Work orders (tags) they are spread over.")] = 2_000,
              runs: Annotated[int, typer.Option(min=1, help="Requests per page; the median is reported.")] = 5,
              seed: int = 0) -> None:
    """The dashboard's pages over a synthetic history of JOBS jobs under TAGS work orders (a fresh SQLite
    database in a temporary directory): each page requested through the real app in-process RUNS times,
    median and slowest (ms)."""
    from app.bench.dashboard import run_dashboard

    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeElapsedColumn(), console=err) as bar:
        task = bar.add_task("seeding the history (jobs)", total=jobs)
        result = run_dashboard(jobs=jobs, tags=tags, runs=runs, seed=seed,
                               seeding=lambda n: bar.advance(task, n),
                               timing=lambda name: bar.update(task, description=f"timing {name}"))
    h = result["history"]
    table = Table(title=f"Dashboard pages over {h['jobs']} jobs, {h['outcomes']} outcomes, {h['tags']} tags "
                        f"(median of {runs})")
    for column in ("page", "path", "median ms", "slowest ms", "KiB"):
        table.add_column(column, justify="left" if column in ("page", "path") else "right")
    for name, p in result["pages"].items():
        table.add_row(name, p["path"], f"{p['median_ms']:.0f}", f"{p['max_ms']:.0f}", f"{p['bytes'] / 1024:.0f}")
    out.print(table)
    _write(result, json_path)


@bench_cli.command("graph")
def graph(json_path: JsonOpt = None,
          scales: Annotated[str, typer.Option(help="Comma-separated graph sizes, in multiples of the seed graph.")] = "1,25",
          runs: Annotated[int, typer.Option(min=1, help="Requests of each kind per scale; the median is reported.")] = 20,
          train_steps: Annotated[int, typer.Option(min=0, help="Steps of the first model and of the session timed at "
                                                   "each scale (0: no training).")] = 200) -> None:
    """The graph reads behind a job on a known task, an upload check and an entity's page, on the seed graph
    grown to each of SCALES times its size (renamed copies of its objects and tasks, a fresh SQLite database in
    a temporary directory): each request through the real app in-process RUNS times, median and slowest (ms).
    Then what learning costs at that size: ms a step of a first model and of a continual session (TRAIN_STEPS
    each), and the seconds a new version takes to load in an API process."""
    from app.bench.graph import run_graph

    try:
        sizes = [int(s) for s in scales.split(",")]
        if not sizes or min(sizes) < 1:
            raise ValueError
    except ValueError:
        raise typer.BadParameter(f"{scales!r}: give whole numbers of at least 1, separated by commas",
                                 param_hint="--scales") from None
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeElapsedColumn(), console=err) as bar:
        task = bar.add_task("growing the graph (copies)", total=sum(s - 1 for s in sizes) or 1)
        result = run_graph(scales=sizes, runs=runs, train_steps=train_steps, growing=lambda scale, n: bar.advance(task, n),
                           timing=lambda scale, name: bar.update(task, description=f"×{scale}: timing {name}"),
                           training=lambda scale, p: bar.update(
                               task, description=f"×{scale}: training step {p.step}/{p.steps}, loss {p.loss:.3f}"))
    title = f"Graph reads by the graph's size (median of {runs})"
    learned = ("first model ms/step", "session ms/step", "version load s")
    table = Table(title=title + (f"; learning, {train_steps} steps each" if train_steps else ""))
    for column in ("scale", "triples", *result["scales"][0]["requests"], *(learned if train_steps else ())):
        table.add_column(column, justify="right")
    for row in result["scales"]:
        cells = [f"{r['median_ms']:.1f} ms" for r in row["requests"].values()]
        if train_steps:
            learning = row["learning"]
            cells += [f"{learning['first_model_ms_per_step']:.0f}", f"{learning['session_ms_per_step']:.0f}",
                      f"{learning['version_load_seconds']:.2f}"]
        table.add_row(f"×{row['scale']}", f"{row['triples']:,}", *cells)
    out.print(table)
    _write(result, json_path)
