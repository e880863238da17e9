"""`irmkg-sim`: the simulated factory's command line."""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from sim_worker.labelling.expert import applicable_tasks
from sim_worker.world.catalog import WORLD_PATH, WorldFileError, load_world

cli = typer.Typer(help="The simulated factory: object world and hybrid robot.", no_args_is_help=True,
                  pretty_exceptions_enable=False)
out = Console()


@cli.callback()
def _root() -> None:
    """irmkg-sim"""


@cli.command("world")
def world(path: Annotated[Path, typer.Option(help="Object-world file.")] = WORLD_PATH) -> None:
    """Check the object-world file and summarise it (classes, instances, affordances)."""
    w = load_world(path)
    seed = w.seed_instances()
    comps = {c.component_class for o in seed for c in o.components}
    out.print(f"{path}: {len({o.object_class for o in seed})} classes, {len(seed)} instances in the seed graph, "
              f"{len(w.instances) - len(seed)} outside it; {len(comps)} component classes, "
              f"{sum(len(o.components) for o in seed)} component uses")
    tasks = Counter(t for o in w.instances.values() for t in applicable_tasks(o))
    out.print("applicable tasks: " + ", ".join(f"{t} {n}" for t, n in tasks.items()))


def main() -> None:
    try:
        cli()
    except WorldFileError as exc:
        sys.stderr.write(f"error: {exc}\n")
        sys.exit(2)
