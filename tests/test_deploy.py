"""The container files, checked where no Docker engine runs: docker-compose.yml parses and wires the
services as documented (the API's health check among them); the Dockerfile builds a CPU-only, non-root image."""

from __future__ import annotations

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text(encoding="utf-8"))


def test_compose_runs_api_trainer_and_a_scalable_sim_worker_on_one_volume():
    services = compose()["services"]
    assert {"api", "trainer", "sim-worker", "postgres"} <= set(services)
    api, trainer, worker = services["api"], services["trainer"], services["sim-worker"]
    assert api["command"][:2] == ["irmkg", "serve"] and {"--no-trainer", "--no-worker", "0.0.0.0"} <= set(api["command"])
    assert trainer["command"] == ["irmkg", "trainer"]
    assert worker["command"] == ["irmkg-sim", "work", "--server", "http://api:8000"]
    assert "IRMKG_SIM_API_KEY" in worker["environment"]
    # --scale needs containers without fixed names or host ports.
    assert "container_name" not in worker and "ports" not in worker
    for name in ("api", "trainer"):
        assert "irmkg-data:/data" in services[name]["volumes"] and services[name]["environment"]["IRMKG_DATA_DIR"] == "/data"
        assert "IRMKG_DATABASE_URL" in services[name]["environment"]
    assert "irmkg-data" in compose()["volumes"]
    assert trainer["depends_on"]["api"]["condition"] == worker["depends_on"]["api"]["condition"] == "service_healthy"
    # Only the API serves HTTP, so only it has a health check (the image has none to inherit).
    assert "/healthz" in " ".join(api["healthcheck"]["test"]) and "healthcheck" not in trainer and "healthcheck" not in worker
    # Published on loopback unless IRMKG_PUBLISH says otherwise.
    assert api["ports"] == ["${IRMKG_PUBLISH:-127.0.0.1}:8000:8000"]


def test_postgres_is_an_optional_profile():
    services = compose()["services"]
    pg = services["postgres"]
    assert pg["image"] == "postgres:16" and pg["profiles"] == ["postgres"]
    assert services["api"]["depends_on"]["postgres"]["required"] is False
    assert "postgresql+psycopg://" in (ROOT / "docker-compose.yml").read_text(encoding="utf-8")


def test_the_image_is_cpu_only_and_non_root_without_a_health_check_to_inherit():
    text = (ROOT / "Dockerfile").read_text(encoding="utf-8")
    assert "download.pytorch.org/whl/cpu" in text and "torch==" in text
    assert "\nUSER irmkg" in text and "\nHEALTHCHECK" not in text
    assert "psycopg" in text and '"--no-worker"' in text
    # the image is held to the same exact versions as `make` (constraints.txt), torch at the Makefile's pin
    assert "COPY pyproject.toml README.md constraints.txt" in text and 'pip install -c constraints.txt ".[postgres]"' in text
    assert "torch==2.13.0" in text and "torch==2.13.0" in (ROOT / "Makefile").read_text(encoding="utf-8")


def test_every_service_of_the_image_runs_under_an_init_that_forwards_signals():
    services = compose()["services"]
    for name in ("api", "trainer", "sim-worker"):
        assert services[name].get("init") is True, name
