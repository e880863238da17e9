"""`irmkg`: the service's command line."""

from __future__ import annotations

import errno
import json
import os
import signal
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from app.baselines import rule_report
from app.bench.cli import bench_cli
from app.config import Settings, get_settings
from app.db import migrate
from app.db.engine import Database
from app.errors import IrmkgError
from app.kg import service as kg_service
from app.kg.paper import PAPER_ENTITIES, PAPER_TRIPLES
from app.kg.schema import GraphSchema, load_schema
from app.kg.triples_io import SourcedTriple

cli = typer.Typer(
    help="IRMKG: manipulation-parameter inference for industrial hybrid robots.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
db_cli = typer.Typer(help="Database migrations.", no_args_is_help=True)
kg_cli = typer.Typer(help="The knowledge graph: seed, statistics, export.", no_args_is_help=True)
cli.add_typer(db_cli, name="db")
cli.add_typer(kg_cli, name="kg")
cli.add_typer(bench_cli, name="bench")
out = Console()
err = Console(stderr=True)


def _open_db(settings: Settings, *, upgrade: bool = True) -> Database:
    db = Database.from_settings(settings)
    if upgrade:
        migrate.ensure_current(db)
    return db


def _schema(settings: Settings) -> GraphSchema:
    return load_schema(settings.schema_path)


@db_cli.command("upgrade")
def db_upgrade(revision: str = typer.Argument("head", help="Target revision.")) -> None:
    """Apply migrations up to REVISION (default: the newest)."""
    db = _open_db(get_settings(), upgrade=False)
    migrate.check_known(migrate.current_revision(db), "the database")
    migrate.upgrade(db, revision)
    out.print(f"database at revision {migrate.current_revision(db)} ({db.url.render_as_string(hide_password=True)})")


@db_cli.command("downgrade")
def db_downgrade(revision: str = typer.Argument(..., help="Target revision, e.g. base or -1.")) -> None:
    """Revert migrations down to REVISION."""
    db = _open_db(get_settings(), upgrade=False)
    migrate.check_known(migrate.current_revision(db), "the database")
    migrate.downgrade(db, revision)
    out.print(f"database at revision {migrate.current_revision(db)}")


@db_cli.command("backup")
def db_backup(
    path: Annotated[Path, typer.Argument(help="The backup file to write.")],
    force: Annotated[bool, typer.Option("--force", help="Overwrite PATH if it exists.")] = False,
) -> None:
    """Take a consistent snapshot of the SQLite database while the service runs (verified, written atomically).

    The file holds the whole state — the graph, model versions with their artifacts, sessions, jobs, outcomes,
    API-key hashes. Keep the data directory's secret.key with it (unless IRMKG_SECRET_KEY is set): the keys are
    hashed with it. On PostgreSQL use pg_dump."""
    from app.db import backup

    settings = get_settings()
    contents = backup.backup(_open_db(settings, upgrade=False), path, force=force)
    out.print(f"backup written: {contents.summary()}", highlight=False, soft_wrap=True)
    if not settings.secret_key and (settings.data_dir / "secret.key").exists():
        out.print(f"keep {settings.data_dir / 'secret.key'} with it: API keys are hashed with that secret",
                  highlight=False, soft_wrap=True)


@db_cli.command("restore")
def db_restore(
    path: Annotated[Path, typer.Argument(help="A backup written by `irmkg db backup`.")],
    yes: Annotated[bool, typer.Option("--yes", help="Replace the database (stop the service first).")] = False,
) -> None:
    """Replace the SQLite database with a backup: verified first, refused while the database is in use; the
    previous file is kept as <name>.before-restore and the restored one upgraded to the newest revision."""
    from app.db import backup

    contents = backup.restore(_open_db(get_settings(), upgrade=False), path, yes=yes)
    out.print(f"restored: {contents.summary()}", highlight=False, soft_wrap=True)


@db_cli.command("current")
def db_current() -> None:
    """Print the database's revision and the newest one."""
    db = _open_db(get_settings(), upgrade=False)
    out.print(f"current: {migrate.current_revision(db)}  head: {migrate.head_revision(db)}")


@cli.command("seed")
def seed(path: Annotated[Path | None, typer.Option(help="Seed triples (TSV); default: the bundled seed.")] = None) -> None:
    """Load the seed graph into the database (idempotent, all-or-nothing)."""
    settings = get_settings()
    db = _open_db(settings)
    result = kg_service.load_seed(db, _schema(settings), path or settings.seed_path)
    if result.added:
        out.print(f"seed loaded: {result.added} new triples (learning session {result.session_id})")
    else:
        out.print(f"seed already loaded ({result.total} triples, learning session {result.session_id})")


def _stats_table(title: str, ours: dict[str, int], paper: dict[str, int], names: list[str]) -> Table:
    table = Table(title=title)
    for col, justify in (("name", "left"), ("ours", "right"), ("paper", "right"), ("deviation", "right")):
        table.add_column(col, justify=justify)  # type: ignore[arg-type]
    for name in names:
        n, p = ours.get(name, 0), paper.get(name)
        dev = f"{(n - p) / p:+.1%}" if p else "—"
        style = "red" if p and abs(n - p) / p > 0.10 else None
        table.add_row(name, str(n), str(p) if p is not None else "—", dev, style=style)
    return table


@kg_cli.command("stats")
def kg_stats(as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of tables.")] = False) -> None:
    """Entity counts per type and triple counts per relation, beside the paper's Tables 1–2."""
    settings = get_settings()
    schema = _schema(settings)
    stats = kg_service.graph_stats(_open_db(settings))
    ordered = {
        "entities": {t: stats["entities"].get(t, 0) for t in schema.entity_types},
        "triples": {r: stats["triples"].get(r, 0) for r in schema.relations},
    }
    if as_json:
        sys.stdout.write(json.dumps(ordered, indent=2) + "\n")
        return
    out.print(_stats_table("Entities (Table 1)", ordered["entities"], PAPER_ENTITIES, list(schema.entity_types)))
    out.print(_stats_table("Triples (Table 2)", ordered["triples"], PAPER_TRIPLES, list(schema.relations)))


class ExportFormat(str, Enum):
    tsv = "tsv"
    jsonl = "jsonl"


@kg_cli.command("export")
def kg_export(
    format: Annotated[ExportFormat, typer.Option("--format", help="tsv or jsonl.")] = ExportFormat.tsv,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="File to write; default: stdout.")] = None,
) -> None:
    """Write every triple of the graph (with the learning session that added it)."""
    settings = get_settings()
    db = _open_db(settings)
    stream = open(output, "w", encoding="utf-8") if output else sys.stdout
    try:
        for line in kg_service.export_lines(db, format.value):
            stream.write(line)
    finally:
        if output:
            stream.close()


@kg_cli.command("build-seed")
def kg_build_seed(
    check: Annotated[bool, typer.Option("--check", help="Fail if the committed files differ from a rebuild.")] = False,
) -> None:
    """Regenerate the seed graph and the §4.3 robot suite from the simulated factory's object world.

    A development tool: it uses the expert labeller, which knows the physics the graph never sees."""
    from sim_worker.labelling import seedgen  # the one place app reaches into the simulated factory

    settings = get_settings()
    build = seedgen.build()
    header_lines = 2  # the seed TSV's comment and column header
    triples = [SourcedTriple(h, r, t, line=line, at=f"{settings.seed_path}:{line}")
               for line, (h, r, t) in enumerate(build.seed_triples, start=1 + header_lines)]
    kg_service.validate_triples(_schema(settings), triples, source=str(settings.seed_path))
    outputs = {
        settings.seed_path: build.seed_tsv(),
        settings.heldout_path: build.heldout_tsv(),
        seedgen.SUITE_PATH: build.suite_json(),
    }
    stale = [p for p, text in outputs.items() if not p.exists() or p.read_text(encoding="utf-8") != text]
    if check:
        if stale:
            err.print("stale: " + ", ".join(map(str, stale)) + " (run `irmkg kg build-seed`)")
            raise typer.Exit(1)
        out.print("seed and suite are current")
    else:
        for p, text in outputs.items():
            p.write_text(text, encoding="utf-8")
            out.print(f"wrote {p}")
    typer.echo(build.report())
    by_name = {t.name: t for t in build.seed_tasks + build.suite}
    judge = lambda item, g, f, c: seedgen.judge(by_name[item["task_instance"]], g, f, c)  # noqa: E731
    typer.echo(rule_report.compare((t.as_dict() for t in build.seed_tasks + build.suite), judge))


keys_cli = typer.Typer(help="API keys.", no_args_is_help=True)
models_cli = typer.Typer(help="Model versions.", no_args_is_help=True)
openapi_cli = typer.Typer(help="The OpenAPI document.", no_args_is_help=True)
cli.add_typer(keys_cli, name="keys")
cli.add_typer(models_cli, name="models")
cli.add_typer(openapi_cli, name="openapi")
OPENAPI_PATH = Path(__file__).resolve().parents[1] / "openapi" / "openapi.json"


def _configure_logging(settings) -> None:
    import logging.config

    from app.config import log_config

    logging.config.dictConfig(log_config(settings.log_level))


def _train_bar(title: str):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bar = Progress(TextColumn(title), BarColumn(), TextColumn("{task.completed}/{task.total} steps"),
                   TextColumn("loss {task.fields[loss]}"), TimeElapsedColumn(), TimeRemainingColumn(), console=err)
    return bar


@keys_cli.command("create")
def keys_create(
    role: Annotated[str, typer.Option(help="admin, client or worker.")],
    name: Annotated[str, typer.Option(help="What the key is for.")] = "",
) -> None:
    """Create an API key and print it (it is stored only as a hash)."""
    from app.auth import keys

    settings = get_settings()
    db = _open_db(settings)
    try:
        _, key = keys.create_key(db, keys.load_secret(settings.secret_key, settings.data_dir), role, name)
    except ValueError as exc:
        err.print(f"error: {exc}")
        raise typer.Exit(2) from None
    typer.echo(key)


@keys_cli.command("list")
def keys_list() -> None:
    """List the API keys: id, prefix, role, name, when created and revoked (never the keys themselves)."""
    from app.auth import keys

    rows = keys.list_keys(_open_db(get_settings()))
    typer.echo(f"{'id':>4}  {'prefix':<16} {'role':<7} {'created (UTC)':<17} {'revoked (UTC)':<17} name")
    for k in rows:
        revoked = f"{k.revoked_at:%Y-%m-%d %H:%M}" if k.revoked_at else "—"
        typer.echo(f"{k.id:>4}  {k.prefix:<16} {k.role:<7} {k.created_at:%Y-%m-%d %H:%M}  {revoked:<17} {k.name}")


@keys_cli.command("revoke")
def keys_revoke(key_id: Annotated[int, typer.Argument(help="The key's id (irmkg keys list).")]) -> None:
    """Revoke an API key: the service refuses it within IRMKG_KEY_CACHE_S (5 s), in every API process."""
    from app.auth import keys

    if not keys.revoke(_open_db(get_settings()), key_id):
        err.print(f"error: no live key with id {key_id} (irmkg keys list shows them)")
        raise typer.Exit(2)
    out.print(f"revoked key {key_id}")


@models_cli.command("prune")
def models_prune(
    keep: Annotated[int, typer.Option(min=1, help="How many of the newest versions keep their artifacts.")],
    yes: Annotated[bool, typer.Option("--yes", help="Prune; without it, only say what would be pruned.")] = False,
) -> None:
    """Free the space of old model versions: empty the artifacts (about 4 MB each at the default size) of all
    but the newest KEEP versions and the active one. Their rows stay — metrics, lineage, checksum — but they
    can no longer be activated (rolled back to)."""
    from app.models import registry

    db = _open_db(get_settings())
    done = registry.prune_artifacts(db, keep=keep, apply=yes)
    one = len(done.kept) == 1
    kept = f"{_versions(done.kept)} {'keeps its artifact' if one else 'keep their artifacts'}"
    if not done.pruned:
        out.print(f"nothing to prune: {kept}")
        return
    what = f"the artifacts of {_versions(done.pruned)} ({done.freed_bytes / 1e6:.1f} MB)"
    if not done.applied:
        out.print(f"would prune {what}; {_versions(done.kept)} would keep {'its' if one else 'theirs'}. "
                  "Run again with --yes.")
        return
    out.print(f"pruned {what}; their metrics and lineage stay, and {kept}. The database reuses the freed space.")


def _versions(numbers: list[int]) -> str:
    """[1, 2, 3, 5] → "versions 1–3, 5"; [4] → "version 4"."""
    runs: list[list[int]] = []
    for n in numbers:
        if runs and n == runs[-1][-1] + 1:
            runs[-1].append(n)
        else:
            runs.append([n])
    listed = ", ".join(f"{r[0]}–{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs)
    return ("version " if len(numbers) == 1 else "versions ") + listed


@openapi_cli.command("export")
def openapi_export(output: Annotated[Path, typer.Option("--output", "-o")] = OPENAPI_PATH) -> None:
    """Write the service's OpenAPI document (default: openapi/openapi.json)."""
    from app.api.app import create_app

    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(openapi_text(create_app()), encoding="utf-8")
    out.print(f"wrote {output}")


def openapi_text(app) -> str:
    return json.dumps(app.openapi(), indent=2, sort_keys=False) + "\n"


@cli.command("config")
def config_show(as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False) -> None:
    """Every IRMKG_* setting: its value now (* where the environment sets it), its default, what it does.
    Secrets are not shown; a database URL's password is hidden."""
    from pydantic_core import to_jsonable_python
    from rich.table import Table

    from app.config import PREFIX, Settings, shown_setting

    settings = get_settings()
    rows = {PREFIX + name.upper(): {"value": shown_setting(name, getattr(settings, name)),
                                    "default": shown_setting(name, field.default),
                                    "set": name in settings.model_fields_set, "description": field.description}
            for name, field in Settings.model_fields.items()}
    if as_json:
        sys.stdout.write(json.dumps(to_jsonable_python(rows), indent=2) + "\n")
        return
    table = Table("variable", "value", "default", "what it does", title="Settings (* set in the environment)")
    for variable, row in rows.items():
        table.add_row(variable, ("* " if row["set"] else "") + _setting_text(row["value"]), _setting_text(row["default"]),
                      row["description"])
    out.print(table)


def _setting_text(value) -> str:
    return "—" if value is None else json.dumps(value) if isinstance(value, (list, bool)) else str(value)


@cli.command("trainer")
def trainer(
    stop_when_stdin_closes: Annotated[bool, typer.Option(help="Stop as on SIGTERM when stdin closes (how `irmkg "
                                                              "serve` ties its trainer to itself).")] = False,
) -> None:
    """Run queued learning sessions one at a time, in order, until stopped (SIGTERM/SIGINT)."""
    from app.trainer import serve_forever

    if stop_when_stdin_closes:
        from app.supervisor import lifeline

        lifeline()
    settings = get_settings()
    _configure_logging(settings)
    db = _open_db(settings)
    serve_forever(db, _schema(settings), settings)


@cli.command("serve")
def serve(
    host: Annotated[str | None, typer.Option(help="Bind address (default 127.0.0.1).")] = None,
    port: Annotated[int | None, typer.Option(help="Port (default 8000).")] = None,
    with_trainer: Annotated[bool, typer.Option("--trainer/--no-trainer", help="Start a trainer process.")] = True,
    with_worker: Annotated[bool, typer.Option("--worker/--no-worker", help="Start a local MuJoCo sim worker.")] = True,
    workers: Annotated[int | None, typer.Option(min=1, help="API worker processes (default IRMKG_WEB_WORKERS, 1).")] = None,
) -> None:
    """Migrate, seed on first start, write the first admin key to <data dir>/initial-admin.key, train the first
    model if there is none, start the trainer and a local sim worker, serve."""
    import uvicorn

    from app.api.app import create_app, prepare
    from app.auth import keys
    from app.config import log_config
    from app.supervisor import Child, Supervisor
    from app.trainer import ensure_initial_model

    settings = get_settings()
    _configure_logging(settings)
    host, port = host or settings.host, port or settings.port
    _check_can_listen(host, port)  # before minutes of migrating, seeding and training the first model
    db, schema = prepare(settings)
    secret = keys.load_secret(settings.secret_key, settings.data_dir)
    _first_admin_key(db, secret, settings)  # before training the first model: a refusal comes at once
    with _train_bar("training the first model") as bar:
        task = bar.add_task("train", total=settings.initial_steps, loss="—")
        version = ensure_initial_model(db, schema, settings,
                                       progress=lambda p: bar.update(task, completed=p.step, loss=f"{p.loss:.4f}"))
    if version:
        out.print(f"model version {version} trained and active")
    children: list[Child] = []
    if with_trainer:
        children.append(Child("trainer", [sys.executable, "-m", "app.cli", "trainer", "--stop-when-stdin-closes"]))
    if with_worker:
        # The sim worker is a separate program talking HTTP; its worker key lives only in its environment.
        key = keys.replace_named_key(db, secret, "worker", "local sim worker (irmkg serve)")
        env = {**os.environ, "IRMKG_SIM_API_KEY": key}
        children.append(Child("sim worker", [sys.executable, "-m", "sim_worker", "work", "--stop-when-stdin-closes",
                                             "--server", f"http://{_client_host(host)}:{port}"], env=env))
    supervisor = Supervisor(children)
    supervisor.start()
    out.print(f"serving on http://{host}:{port}  (docs: http://{host}:{port}/docs)")
    try:
        # uvicorn drains on SIGTERM, then raises it again under the handler it found: make that one exit
        # through `finally`, so the trainer and the worker are stopped too, not orphaned.
        signal.signal(signal.SIGTERM, _exit_on_sigterm)
        # The children have their own session, so a closed terminal's SIGHUP reaches only `serve`: exit
        # through `finally` then too, stopping them, instead of dying and leaving them running.
        signal.signal(signal.SIGHUP, _exit_on_sigterm)
        workers = workers or settings.web_workers
        # One process: the app object. Several: uvicorn imports the factory in each (same environment, so
        # the same settings); each loads the active model and follows activations on its own.
        target = create_app(settings) if workers == 1 else "app.api.app:create_app"
        # access_log off: the service writes its own JSON line per request (request id, status, ms).
        uvicorn.run(target, factory=workers > 1, workers=workers, host=host, port=port, log_level=settings.log_level,
                    log_config=log_config(settings.log_level), access_log=False, timeout_keep_alive=settings.keep_alive_s, timeout_graceful_shutdown=20,
                    forwarded_allow_ips=settings.forwarded_allow_list)
    finally:
        supervisor.stop()


class ServeError(IrmkgError):
    code = "serve"


ADMIN_KEY_FILE = "initial-admin.key"


def _first_admin_key(db: Database, secret: bytes, settings: Settings) -> None:
    """With no API key yet, create an admin key into a new 0600 file in the data directory — never on stdout,
    which a container's logs keep — and say where it is; remind the operator while that file is left."""
    from app.auth import keys

    path = (settings.data_dir / ADMIN_KEY_FILE).resolve()
    if keys.count_keys(db) > 0:
        if path.exists():
            out.print(f"{path} still holds the first admin key: store the key and delete the file", highlight=False,
                      soft_wrap=True)
        return
    settings.check_data_dir()  # on PostgreSQL with IRMKG_SECRET_KEY nothing else needs it
    try:
        keys.create_key_file(db, secret, path, "created on first start")
    except FileExistsError:
        raise ServeError(f"{path}: already exists, but the database has no API key (left from another database?): "
                         "delete or move it, then start again") from None
    out.print(f"admin API key written to {path} (mode 0600; the service keeps only its hash)", highlight=False,
              soft_wrap=True)
    out.print("store the key somewhere safe (a password manager or secret store), then delete that file",
              highlight=False, soft_wrap=True)


def _check_can_listen(host: str, port: int) -> None:
    """Refuse at once an address uvicorn could not bind (a port in use, a host not of this machine)."""
    import socket

    if not 1 <= port <= 65535:
        raise ServeError(f"--port {port}: not a port (1-65535)")
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does
            probe.bind(address)
    except OSError as exc:
        why = "in use by another process" if getattr(exc, "errno", None) == errno.EADDRINUSE else (exc.strerror or str(exc))
        raise ServeError(f"cannot listen on {host}:{port}: {why} (choose another with --port / IRMKG_PORT, "
                         "--host / IRMKG_HOST)") from None


def _exit_on_sigterm(*_) -> None:
    raise SystemExit(0)


def _client_host(bind: str) -> str:
    return "127.0.0.1" if bind in ("0.0.0.0", "::", "") else bind


def main() -> None:
    from sqlalchemy.exc import OperationalError

    try:
        cli()
    except IrmkgError as exc:
        sys.stderr.write(f"error [{exc.code}]: {exc}\n")
        sys.exit(2)
    except OperationalError as exc:  # the database cannot be reached or used: say so in one line
        why = str(exc.orig).strip().splitlines()[0] if exc.orig is not None else "unknown error"
        try:
            where = Database.from_settings(get_settings()).url.render_as_string(hide_password=True)
        except Exception:  # noqa: BLE001 - only for the message
            where = "the database"
        sys.stderr.write(f"error [database]: {where}: {why}\n")
        sys.exit(3)


if __name__ == "__main__":
    main()
