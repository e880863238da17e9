"""The one settings object of the service, read once from `IRMKG_*` environment variables."""

from __future__ import annotations

import difflib
import json
import logging
import os
import tempfile
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from pydantic_settings.exceptions import SettingsError

from app.errors import IrmkgError

PACKAGE_DIR = Path(__file__).resolve().parent
PREFIX = "IRMKG_"
# IRMKG_* variables other programs of the project read (the sim worker, compose, the MES example, the tests).
OTHER_VARIABLES = frozenset({"IRMKG_SIM_API_KEY", "IRMKG_PUBLISH", "IRMKG_ADMIN_KEY", "IRMKG_CLIENT_KEY",
                             "IRMKG_TEST_POSTGRES"})


class ConfigError(IrmkgError):
    """A bad IRMKG_* setting; the message names the variable."""

    code = "config"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="IRMKG_", extra="ignore")

    data_dir: Path = Field(default=Path("data"), description="Where the SQLite file and model artifacts live.")
    database_url: str | None = Field(default=None, description="SQLAlchemy URL; default: SQLite file in data_dir.")
    schema_path: Path = Field(default=PACKAGE_DIR / "kg" / "schemas" / "irmkg.toml",
                              description="The IRMKG schema: entity types, relations, closed vocabularies, setpoints.")
    seed_path: Path = Field(default=PACKAGE_DIR / "kg" / "data" / "irmkg_seed.tsv",
                            description="The seed graph `irmkg seed` and the first start load.")
    sqlite_busy_timeout_ms: int = Field(default=10_000, ge=0, description="How long a SQLite write waits for the lock "
                                        "before the request is answered 503 database_unavailable (ms).")
    secret_key: str | None = Field(default=None, description="Server secret for API-key hashes; default: data_dir/secret.key.")

    # HTTP service
    host: str = Field(default="127.0.0.1", description="The address `irmkg serve` listens on (0.0.0.0: every interface).")
    port: int = Field(default=8000, ge=1, le=65535, description="The port `irmkg serve` listens on.")
    web_workers: int = Field(default=1, ge=1, description="API worker processes `irmkg serve` runs (uvicorn workers); "
                             "each loads the active model and swaps it on its own.")
    keep_alive_s: int = Field(default=75, gt=0, description="How long an idle keep-alive connection stays open (s). "
                                "Longer than clients' pool expiry (httpx: 5 s), so a client never reuses a "
                                "connection the server is closing at that moment.")
    prediction_memo: bool = Field(default=True, description="Keep each known task instance's rendered answer for the "
                                  "life of the model version (answers are a pure function of the version).")
    max_body_bytes: int = Field(default=5 * 1024 * 1024, description="The largest request body taken; beyond it 413.")
    batch_max_items: int = Field(default=500, description="Items a batch (predictions, jobs) may hold; beyond it 413.")
    model_poll_s: float = Field(default=1.0, description="How often an API process checks for a newly activated model.")
    key_cache_s: float = Field(default=5.0, description="How long a verified API key is trusted without a lookup.")
    rate_limit_per_s: float = Field(default=500.0, ge=0, description="Requests per second per API key and API process "
                                    "(0: no limit); beyond it 429 with Retry-After.")
    rate_limit_burst: float = Field(default=1000.0, ge=1, description="Requests a key may send at once before the rate applies.")

    cookie_secure: bool | None = Field(default=None, description="Mark cookies (the dashboard session) Secure: true "
                                       "behind a TLS-terminating proxy that does not tell the service (X-Forwarded-"
                                       "Proto from a trusted proxy); default: only when the request came over https.")
    login_max_failures: int = Field(default=10, ge=0, description="Failed dashboard logins allowed per client address "
                                    "within IRMKG_LOGIN_FAILURE_WINDOW_S; beyond them 429 with Retry-After (0: no limit).")
    login_failure_window_s: float = Field(default=600.0, gt=0, description="The window failed logins are counted in (s).")
    forwarded_allow_ips: str = Field(default="127.0.0.1,::1", description="Peers trusted to set X-Forwarded-For and "
                                     "X-Forwarded-Proto (the client address of the sign-in limit and "
                                     "IRMKG_METRICS_ALLOW_FROM, the scheme): comma-separated addresses and networks "
                                     "(CIDR), e.g. the reverse proxy's; empty: none; *: any peer.")

    # Training and the trainer process
    dim: int = Field(default=100, description="The embedding dimension of the first model (sessions keep their parent's).")
    initial_steps: int = Field(default=3000, description="Training steps of the first model.")
    session_steps: int = Field(default=1500, description="Training steps of one continual learning session.")
    session_heldout_share: float = Field(default=0.15, description="The share of an upload's parameter triples a "
                                         "session holds out to test its model (the next session learns them).")
    remember_sample: int = Field(default=300, description="Earlier parameter triples a session's REM is measured on.")
    activation_min_rem: float = Field(default=0.95, description="The REM a session's model needs to be activated.")
    trainer_poll_s: float = Field(default=1.0, description="How often an idle trainer looks for a queued session (s).")
    trainer_stale_after_s: float = Field(default=120.0, description="A running session whose trainer sent no heartbeat "
                                         "for this long goes back to the queue (s).")
    trainer_max_attempts: int = Field(default=3, description="Trainer deaths a session survives before it fails.")

    # Simulation jobs
    job_lease_s: float = Field(default=60.0, description="A claimed job's lease unless the worker asks for another (s).")
    job_max_attempts: int = Field(default=3, description="Claims a job gets before an expired lease makes it dead.")
    job_review_below: float = Field(default=0.0, ge=0.0, le=1.0, description=(
        "Method-irmkg jobs whose probability that all three choices are right is under this are held for a person "
        "to release (POST /v1/jobs/{id}/release) instead of queued; 0 holds none. A job's review_below overrides it."))
    job_review_within_s: float = Field(default=8 * 3600.0, ge=0.0, le=30 * 24 * 3600.0, description=(
        "A held job not released within this is cancelled (a job.cancelled webhook, reason review_expired), so a "
        "work order nobody reviews still ends; 0 keeps held jobs until released or cancelled. A job's "
        "review_within_s overrides it (s)."))
    job_review_remind_s: float = Field(default=3600.0, ge=0.0, description=(
        "A held job's job.review_due webhook goes out this long before its review_by, once — for waits longer "
        "than this; 0 sends none (s)."))
    job_review_poll_s: float = Field(default=5.0, gt=0.0, description="How often an API process looks for held "
                                     "jobs past their review_by (s).")

    # MES integration: idempotent submissions and webhooks
    idempotency_ttl_s: float = Field(default=24 * 3600.0, description="How long an Idempotency-Key is remembered (s).")
    idempotency_stale_s: float = Field(default=300.0, description="An in-progress key older than this (its request's "
                                                                  "process died) may be taken over (s).")
    webhook_dispatcher: bool = Field(default=True, description="Run the webhook dispatcher thread in API processes.")
    webhook_poll_s: float = Field(default=1.0, description="How often the dispatcher looks for due deliveries (s).")
    webhook_timeout_s: float = Field(default=10.0, description="Timeout of one delivery attempt (s).")
    webhook_lease_s: float = Field(default=60.0, description="A claimed delivery's lease; after it another process "
                                                             "may retry it (s).")
    webhook_retry_schedule_s: list[float] = Field(
        default=[5.0, 30.0, 120.0, 600.0, 3600.0, 6 * 3600.0],
        description="Delay before the 2nd, 3rd, … attempt (s); the last one repeats. JSON list in the environment.")
    webhook_max_attempts: int = Field(default=8, description="Attempts before a delivery is given up (failed).")
    webhook_retention_days: float = Field(default=30, ge=0, description="How long the delivery log keeps a delivery "
                                          "after it ended (succeeded, failed, cancelled), with its attempts and event "
                                          "(days); 0 keeps it for ever.")
    webhook_allow_http: bool = Field(default=False, description="Accept http:// webhook URLs to hosts other than "
                                                                "loopback (e.g. a private container network).")
    webhook_allow_networks: list[str] = Field(
        default=[], description="Networks (CIDR) webhook receivers may be in besides public addresses, e.g. the MES "
        "subnet [\"10.20.0.0/16\"], or [\"127.0.0.0/8\"] for a receiver on this host. Loopback, private, link-local "
        "(cloud metadata), shared, multicast and reserved addresses are refused otherwise. JSON list in the environment.")

    # Operations
    log_level: Literal["debug", "info", "warning", "error"] = Field(
        default="info", description="The lowest level written to the JSON log on stderr; at debug it also holds an "
        "idle sim worker's empty job polls (one per worker per second).")
    metrics_enabled: bool = Field(default=True, description="Serve /metrics (Prometheus text format).")
    metrics_allow_from: list[str] = Field(default=[], description="Networks (CIDR) allowed to scrape /metrics; "
                                                                  "empty: anyone. JSON list in the environment.")

    @field_validator("log_level", mode="before")
    @classmethod
    def _level_in_any_case(cls, value):
        return value.lower() if isinstance(value, str) else value

    @field_validator("database_url")
    @classmethod
    def _parseable_url(cls, value: str | None) -> str | None:
        if not value:
            return None
        from sqlalchemy.engine import make_url
        from sqlalchemy.exc import ArgumentError

        try:
            url = make_url(value)
        except ArgumentError:
            raise ValueError("not a database URL (e.g. sqlite:////data/irmkg.sqlite3 or "
                             "postgresql+psycopg://user:password@host/db)") from None
        if url.get_backend_name() not in ("sqlite", "postgresql"):
            raise ValueError(f"unsupported database {url.get_backend_name()!r} (sqlite or postgresql)")
        return value

    @field_validator("metrics_allow_from")
    @classmethod
    def _networks(cls, value: list[str]) -> list[str]:
        import ipaddress

        for network in value:
            try:
                ipaddress.ip_network(network, strict=False)
            except ValueError:
                raise ValueError(f"{network!r} is not a network (CIDR, e.g. 10.0.0.0/8)") from None
        return value

    @field_validator("forwarded_allow_ips")
    @classmethod
    def _peers(cls, value: str) -> str:
        import ipaddress

        items = [item.strip() for item in value.split(",") if item.strip()]
        if items == ["*"]:
            return "*"
        for item in items:
            if item == "*":
                raise ValueError("* (any peer) cannot be combined with addresses")
            try:
                ipaddress.ip_network(item) if "/" in item else ipaddress.ip_address(item)
            except ValueError as exc:
                if "host bits" in str(exc):
                    raise ValueError(f"{item!r} has host bits set (the network is "
                                     f"{ipaddress.ip_network(item, strict=False)})") from None
                raise ValueError(f"{item!r} is not an IP address or network (e.g. 127.0.0.1,10.0.0.0/8 or *)") from None
        return ",".join(items)

    @property
    def forwarded_allow_list(self) -> list[str] | str:
        """`forwarded_allow_ips` as uvicorn takes it: "*" or a list of addresses and networks."""
        return "*" if self.forwarded_allow_ips == "*" else [i for i in self.forwarded_allow_ips.split(",") if i]

    def check_data_dir(self) -> None:
        """Create the data directory if needed and check that files can be written in it."""
        try:
            self.data_dir.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=self.data_dir):
                pass
        except OSError as exc:
            raise ConfigError(f"IRMKG_DATA_DIR={self.data_dir}: not a writable directory "
                              f"({exc.strerror or exc})") from None

    @property
    def heldout_path(self) -> Path:
        """Independent test task instances for the continual benchmark (generated beside the seed)."""
        return self.seed_path.with_name("irmkg_heldout.tsv")

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'irmkg.sqlite3').resolve()}"


def load_settings() -> Settings:
    """The settings from the environment; a bad or unknown IRMKG_* variable is a ConfigError naming it."""
    fields = {PREFIX + name.upper() for name in Settings.model_fields}
    for var in sorted(os.environ):
        if var.upper().startswith(PREFIX) and var.upper() not in fields | OTHER_VARIABLES:
            close = difflib.get_close_matches(var.upper(), sorted(fields), n=1)
            raise ConfigError(f"{var}: unknown setting" + (f" (did you mean {close[0]}?)" if close else ""))
    if "FORWARDED_ALLOW_IPS" in os.environ and PREFIX + "FORWARDED_ALLOW_IPS" not in os.environ:
        # uvicorn's own variable, which `serve` no longer lets through: refused rather than silently ignored.
        raise ConfigError("FORWARDED_ALLOW_IPS: not read by irmkg; set IRMKG_FORWARDED_ALLOW_IPS (the same list) instead")
    try:
        return Settings()
    except SettingsError as exc:  # a list or other complex value that is not JSON
        field = str(exc).split('"')[1] if str(exc).count('"') >= 2 else "*"
        raise ConfigError(f"{PREFIX}{field.upper()}: not valid JSON (a list is written [1, 2])") from None
    except ValidationError as exc:
        first = exc.errors()[0]
        name = PREFIX + str(first["loc"][0]).upper() if first["loc"] else "IRMKG_*"
        value = os.environ.get(name, "")
        shown = f"={value[:80]!r}" if "DATABASE_URL" not in name and "SECRET" not in name else ""
        more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        raise ConfigError(f"{name}{shown}: {first['msg'].removeprefix('Value error, ')}{more}") from None


SECRET_SETTINGS = frozenset({"secret_key"})


def shown_setting(name: str, value):
    """A setting's value as `irmkg config` shows it: a secret as "(hidden)", a database URL without its password."""
    if value is None:
        return None
    if name in SECRET_SETTINGS:
        return "(hidden)"
    if name == "database_url":
        from sqlalchemy.engine import make_url

        return make_url(value).render_as_string(hide_password=True)
    return str(value) if isinstance(value, Path) else value


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return load_settings()


class JsonLogFormatter(logging.Formatter):
    """One JSON object per line: time (UTC), level, logger, message — or the fields of a message that is a
    JSON object itself (the access log's request lines) — and the traceback of an exception."""

    def format(self, record: logging.LogRecord) -> str:
        entry: dict = {"ts": datetime.fromtimestamp(record.created, timezone.utc).isoformat(timespec="milliseconds"),
                       "level": record.levelname.lower(), "logger": record.name}
        message = record.getMessage()
        fields = None
        if message.startswith("{"):
            try:
                fields = json.loads(message)
            except ValueError:
                pass
        if isinstance(fields, dict):
            entry.update(fields)
        else:
            entry["message"] = message
        if record.exc_info:
            entry["exception"] = self.formatException(record.exc_info)
        return json.dumps(entry, default=str)


def log_config(level: str = "info") -> dict:
    """The service's logging, for dictConfig: JSON lines on stderr from `level` up, uvicorn's loggers included.
    uvicorn applies it itself in each of its worker processes (`irmkg serve --workers N`), which do not inherit it."""
    level = level.upper()
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"json": {"()": "app.config.JsonLogFormatter"}},
        "handlers": {"stderr": {"class": "logging.StreamHandler", "formatter": "json", "stream": "ext://sys.stderr"}},
        "root": {"level": level, "handlers": ["stderr"]},
        "loggers": {name: {"level": level, "handlers": [], "propagate": True}
                    for name in ("uvicorn", "uvicorn.error", "uvicorn.access")},
    }
