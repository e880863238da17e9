"""`irmkg-sim`: the simulated factory's command line: the object world, single episodes, the worker that
executes the service's jobs, and the evaluations (Table 4, the seed check)."""

from __future__ import annotations

import json
import os
import sys
from collections import Counter
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from sim_worker.labelling.expert import applicable_tasks
from sim_worker.world.catalog import WORLD_PATH, WorldFileError, load_world
from sim_worker.world.physics import PLACEMENT_JITTER_M, TASKS

cli = typer.Typer(help="The simulated factory: object world, hybrid robot in MuJoCo, sim worker, evaluations.",
                  no_args_is_help=True, pretty_exceptions_enable=False)
out = Console(stderr=True)
KEY_ENV = "IRMKG_SIM_API_KEY"


@cli.callback()
def _root() -> None:
    """irmkg-sim"""


@cli.command("world")
def world(path: Annotated[Path, typer.Option(help="Object-world file.")] = WORLD_PATH) -> None:
    """Check the object-world file and summarise it (classes, instances, affordances)."""
    w = load_world(path)
    seed = w.seed_instances()
    comps = {c.component_class for o in seed for c in o.components}
    typer.echo(f"{path}: {len({o.object_class for o in seed})} classes, {len(seed)} instances in the seed graph, "
               f"{len(w.instances) - len(seed)} outside it; {len(comps)} component classes, "
               f"{sum(len(o.components) for o in seed)} component uses")
    tasks = Counter(t for o in w.instances.values() for t in applicable_tasks(o))
    typer.echo("applicable tasks: " + ", ".join(f"{t} {n}" for t, n in tasks.items()))


@cli.command("run")
def run(
    task_instance: Annotated[str, typer.Option(help="<Task>_<Object_Instance>, e.g. Lift_Stepper_Motor_NEMA23_76.")],
    gripper: Annotated[str, typer.Option(help="End effector, e.g. Parallel_Jaw_Gripper.")],
    force: Annotated[str, typer.Option(help="Weak, Medium or Strong.")],
    component: Annotated[str, typer.Option(help="Component class (or category) to take.")],
    seed: Annotated[int, typer.Option(min=0, help="The job's seed: 0 places the object at the table centre, others "
                                                  f"up to {PLACEMENT_JITTER_M * 1000:g} mm off in x and y.")] = 0,
    image: Annotated[Path | None, typer.Option(help="Save a rendered PNG of the final state (needs OpenGL).")] = None,
) -> None:
    """Run one episode in MuJoCo and print its outcome and evidence as JSON."""
    from sim_worker.sim.episode import Episode

    task, _, name = task_instance.partition("_")
    if task not in TASKS:
        raise typer.BadParameter(f"{task_instance!r} does not start with a task category ({', '.join(TASKS)})",
                                 param_hint="--task-instance")
    w = load_world()
    if name not in w.instances:
        raise typer.BadParameter(f"no object {name!r} in {w.source}", param_hint="--task-instance")
    episode = Episode(w.instances[name], task, gripper, force, component, seed)
    result = episode.run()
    typer.echo(json.dumps({"task_instance": task_instance, **result.as_dict()}, indent=1))
    if image is not None:
        _render(episode, image)
    raise typer.Exit(0 if result.success else 1)


def _render(episode, path: Path) -> None:
    try:
        import mujoco

        with mujoco.Renderer(episode.cell.model, 720, 960) as renderer:
            cam = mujoco.MjvCamera()
            cam.lookat[:] = [0.0, -0.1, 0.5]
            cam.distance, cam.azimuth, cam.elevation = 2.2, 120, -25
            renderer.update_scene(episode.cell.data, cam)
            pixels = renderer.render()
    except Exception as exc:  # no OpenGL context on a headless machine
        out.print(f"[yellow]no image: rendering needs an OpenGL context ({type(exc).__name__}: {exc})[/yellow]")
        return
    import struct
    import zlib  # noqa: E401 - a minimal PNG writer, so rendering needs no imaging library

    h, w_, _ = pixels.shape
    raw = b"".join(b"\x00" + pixels[y].tobytes() for y in range(h))
    chunk = lambda kind, data: struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))  # noqa: E731
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w_, h, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    out.print(f"image written to {path}")

LOG_LEVELS = ("debug", "info", "warning", "error")  # as the service's IRMKG_LOG_LEVEL


@cli.command("work")
def work(
    server: Annotated[str, typer.Option(help="The service's base URL.")] = "http://127.0.0.1:8000",
    api_key: Annotated[str | None, typer.Option(help=f"A worker-role API key (or ${KEY_ENV}).")] = None,
    concurrency: Annotated[int, typer.Option(min=1, max=32, help="Worker processes (one episode at a time each).")] = 1,
    lease: Annotated[float, typer.Option(min=5, max=600, help="Lease length, s.")] = 60.0,
    name: Annotated[str, typer.Option(help="Worker name in the job records (default host-pid).")] = "",
    max_jobs: Annotated[int | None, typer.Option(help="Stop after this many jobs (per process).")] = None,
    idle_exit: Annotated[float | None, typer.Option(help="Stop after this many seconds with an empty queue.")] = None,
    stop_when_stdin_closes: Annotated[bool, typer.Option(help="Stop as on SIGTERM when stdin closes (how `irmkg "
                                                              "serve` ties its local worker to itself).")] = False,
    log_level: Annotated[str, typer.Option(envvar="IRMKG_LOG_LEVEL", help="The lowest level logged (JSON lines on "
                                           "stderr): debug, info, warning or error.")] = "info",
) -> None:
    """Poll the service for task jobs, execute them in MuJoCo and post the outcomes (until SIGTERM)."""
    from sim_worker.worker import WorkerConfig, configure_logging, lifeline, run_workers

    if stop_when_stdin_closes:
        lifeline()

    key = api_key or os.environ.get(KEY_ENV)
    if not key:
        raise typer.BadParameter(f"give --api-key or set {KEY_ENV}", param_hint="--api-key")
    if log_level.lower() not in LOG_LEVELS:
        raise typer.BadParameter(f"'{log_level}' is not one of {', '.join(LOG_LEVELS)}", param_hint="--log-level")
    configure_logging(log_level.lower())
    code = run_workers(WorkerConfig(server=server.rstrip("/"), api_key=key, name=name, lease_s=lease,
                                    max_jobs=max_jobs, idle_exit_s=idle_exit, log_level=log_level.lower()), concurrency)
    raise typer.Exit(code)


def _bar(label: str) -> Progress:
    return Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=out)


@cli.command("validate-seed")
def validate_seed(
    workers: Annotated[int, typer.Option(min=1, max=32, help="Local processes.")] = 2,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the result as JSON.")] = None,
    min_rate: Annotated[float, typer.Option(help="Exit 1 when the success rate is lower.")] = 0.98,
) -> None:
    """Run every seed task instance with the expert's parameters in simulation."""
    from sim_worker import evaluate

    with _bar("seed episodes") as bar:
        t = bar.add_task("seed", total=None)
        result = evaluate.validate_seed(workers, lambda i, n: bar.update(t, completed=i, total=n))
    for f in result["failures"]:
        typer.echo(f"FAIL {f['task']}_{f['object']}: {f['gripper']} {f['force']} on {f['component']}: "
                   f"{f['failure_reason']} — {f['message']}")
    for task, c in result["by_task"].items():
        typer.echo(f"{task:<8} {c.get('success', 0)}/{c['total']}")
    typer.echo(f"expert parameters succeed on {result['success']}/{result['episodes']} seed task instances "
               f"({result['rate']:.1%}) in {result['wall_seconds']} s wall, {result['sim_seconds']} s simulated "
               f"({result['real_time_factor_per_worker']}× real time per worker)")
    if json_path:
        json_path.write_text(json.dumps(result, indent=1) + "\n")
    raise typer.Exit(0 if result["rate"] >= min_rate else 1)


@cli.command("evaluate")
def evaluate_cmd(
    suite: Annotated[str, typer.Option(help="Suite name (paper-table4) or a suite JSON file.")] = "paper-table4",
    methods: Annotated[str, typer.Option(help="Comma-separated: irmkg, rule (service) or expert (offline).")] = "irmkg,rule",
    server: Annotated[str | None, typer.Option(help="The service's base URL; without it: offline, expert only.")] = None,
    api_key: Annotated[str | None, typer.Option(help=f"A client-role API key (or ${KEY_ENV}_CLIENT).")] = None,
    workers: Annotated[int, typer.Option(min=1, max=32, help="Offline: local processes.")] = 2,
    timeout: Annotated[float, typer.Option(help="Give up waiting for outcomes after this many seconds.")] = 900.0,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write Table 4 as JSON.")] = None,
    seed: Annotated[int, typer.Option(min=0, max=2**31 - 1, help="Every episode's seed: 0 (the default) places "
                                      "each object at the table centre, others up to "
                                      f"{PLACEMENT_JITTER_M * 1000:g} mm off.")] = 0,
    retries: Annotated[int, typer.Option(min=0, max=5, help="Method irmkg: after a physical failure, try the "
                                         "model's next alternatives up to this many times (Table 4 still counts "
                                         "the first choices; the tasks recovered are listed).")] = 0,
) -> None:
    """Reproduce the paper's Table 4: submit the suite as jobs per method, wait for the outcomes, compare."""
    from sim_worker import evaluate

    doc = evaluate.load_suite(suite)
    wanted = [m.strip() for m in methods.split(",") if m.strip()]
    if server is None:
        if wanted != ["expert"]:
            raise typer.BadParameter("offline (no --server) runs only --methods expert: the other methods' "
                                     "parameters come from the service", param_hint="--methods")
        with _bar("episodes") as bar:
            t = bar.add_task("suite", total=len(doc["tasks"]))
            result = evaluate.offline_expert(doc, workers, lambda i, n: bar.update(t, completed=i), seed)
    else:
        bad = [m for m in wanted if m not in ("irmkg", "rule")]
        if bad:
            raise typer.BadParameter(f"unknown method(s) {', '.join(bad)} (service methods: irmkg, rule)",
                                     param_hint="--methods")
        key = api_key or os.environ.get(f"{KEY_ENV}_CLIENT")
        if not key:
            raise typer.BadParameter(f"give --api-key or set {KEY_ENV}_CLIENT", param_hint="--api-key")
        with _bar("outcomes") as bar:
            t = bar.add_task("jobs", total=None)
            ev = evaluate.ServiceEvaluation(server.rstrip("/"), key, timeout,
                                            progress=lambda i, n: bar.update(t, completed=i, total=n), seed=seed,
                                            retries=retries)
            result = ev.run(doc, wanted)
    typer.echo(evaluate.render(result, wanted))
    for f in result.get("failures", []):
        job = f" (job {f['job_id']})" if f.get("job_id") is not None else ""
        typer.echo(f"FAIL {f.get('method', 'expert')} {f.get('task_instance') or f.get('task_category')}{job}: "
                   f"{f['failure_reason']} — {f['message']}")
    for r in result.get("recovered", []):
        typer.echo(f"RECOVERED irmkg {r['task_instance']} (job {r['job_id']}, alternative {r['alternative']}): "
                   f"{r['gripper']}, {r['force']}, {r['component']}")
    typer.echo(f"wall time {result['wall_seconds']} s")
    if json_path:
        json_path.write_text(json.dumps(result, indent=1) + "\n")


def main() -> None:
    try:
        cli()
    except WorldFileError as exc:
        sys.stderr.write(f"error: {exc}\n")
        sys.exit(2)
