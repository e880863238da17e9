"""A bad IRMKG_* setting stops any command with one line naming the variable (exit 2), and writes nothing."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from app.config import ConfigError, Settings, load_settings


@pytest.mark.parametrize(("variable", "value", "says"), [
    ("IRMKG_PORT", "eighty", "IRMKG_PORT='eighty': Input should be a valid integer"),
    ("IRMKG_PORT", "70000", "IRMKG_PORT='70000': Input should be less than or equal to 65535"),
    ("IRMKG_DATABASE_URL", "localhost:5432/irmkg", "IRMKG_DATABASE_URL: not a database URL"),
    ("IRMKG_DATABASE_URL", "mysql://u:p@h/db", "IRMKG_DATABASE_URL: unsupported database 'mysql'"),
    ("IRMKG_SESION_STEPS", "10", "IRMKG_SESION_STEPS: unknown setting (did you mean IRMKG_SESSION_STEPS?)"),
    ("IRMKG_WEBHOOK_RETRY_SCHEDULE_S", "5,30", "IRMKG_WEBHOOK_RETRY_SCHEDULE_S: not valid JSON"),
    ("IRMKG_METRICS_ALLOW_FROM", '["plant-net"]', "IRMKG_METRICS_ALLOW_FROM='[\"plant-net\"]': 'plant-net' is not a network"),
    ("IRMKG_DATA_DIR", "/sys/irmkg-data", "IRMKG_DATA_DIR=/sys/irmkg-data: not a writable directory"),
    ("IRMKG_FORWARDED_ALLOW_IPS", "10.0.0.1,proxy", "IRMKG_FORWARDED_ALLOW_IPS='10.0.0.1,proxy': 'proxy' is not an IP address or network"),
    ("IRMKG_FORWARDED_ALLOW_IPS", "10.0.0.1/8", "IRMKG_FORWARDED_ALLOW_IPS='10.0.0.1/8': '10.0.0.1/8' has host bits set (the network is 10.0.0.0/8)"),
    ("IRMKG_LOG_LEVEL", "verbose", "IRMKG_LOG_LEVEL='verbose': Input should be 'debug', 'info', 'warning' or 'error'"),
    ("FORWARDED_ALLOW_IPS", "10.0.0.1", "FORWARDED_ALLOW_IPS: not read by irmkg; set IRMKG_FORWARDED_ALLOW_IPS"),
])
@pytest.mark.parametrize("command", [("db", "current"), ("kg", "stats", "--json")])
def test_a_bad_setting_is_one_line_naming_the_variable(tmp_path, variable, value, says, command):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IRMKG_")}
    env.update({"IRMKG_DATA_DIR": str(tmp_path / "data"), variable: value})
    proc = subprocess.run([sys.executable, "-m", "app.cli", *command], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error [config]: {says}"), proc.stderr
    assert not (tmp_path / "data").exists()  # nothing written


def test_the_log_level_is_read_in_any_case(monkeypatch):
    monkeypatch.setenv("IRMKG_LOG_LEVEL", "DEBUG")
    assert load_settings().log_level == "debug"


def test_the_variables_other_programs_read_are_not_unknown_settings(monkeypatch):
    monkeypatch.setenv("IRMKG_SIM_API_KEY", "irmkg_w_x")
    monkeypatch.setenv("IRMKG_PUBLISH", "0.0.0.0")
    assert load_settings().port == Settings().port
    monkeypatch.setenv("IRMKG_PROT", "8001")
    with pytest.raises(ConfigError, match="IRMKG_PROT: unknown setting .did you mean IRMKG_PORT"):
        load_settings()


def test_a_database_url_password_is_never_echoed(monkeypatch):
    monkeypatch.setenv("IRMKG_DATABASE_URL", "oracle://irmkg:hunter2@db/irmkg")
    with pytest.raises(ConfigError) as exc:
        load_settings()
    assert "hunter2" not in str(exc.value)


def test_serve_on_a_read_only_data_dir_stops_in_one_line_before_anything_else(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IRMKG_")}
    import socket

    env.update(IRMKG_DATA_DIR="/sys/irmkg-data")  # read-only even for root
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = str(s.getsockname()[1])
    proc = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--no-trainer", "--no-worker", "--port", port],
                          env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        "error [config]: IRMKG_DATA_DIR=/sys/irmkg-data: not a writable directory (Operation not permitted)"]


def test_serve_refuses_an_untrustworthy_forwarded_allow_ips_in_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IRMKG_")}
    env.update(IRMKG_DATA_DIR=str(tmp_path / "data"), IRMKG_FORWARDED_ALLOW_IPS="127.0.0.1, proxy.local")
    proc = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--no-trainer", "--no-worker", "--port", "1"],
                          env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == ["error [config]: IRMKG_FORWARDED_ALLOW_IPS='127.0.0.1, proxy.local': "
                                        "'proxy.local' is not an IP address or network (e.g. 127.0.0.1,10.0.0.0/8 or *)"]
    assert not (tmp_path / "data").exists()


def test_irmkg_config_lists_every_setting_with_what_it_does_and_shows_no_secret(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IRMKG_")}
    env.update({"IRMKG_DATA_DIR": str(tmp_path / "data"), "IRMKG_PORT": "8123", "IRMKG_SECRET_KEY": "s3cret-value",
                "IRMKG_DATABASE_URL": "postgresql+psycopg://irmkg:pa55word@db.plant/irmkg"})
    proc = subprocess.run([sys.executable, "-m", "app.cli", "config", "--json"], env=env, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    shown = json.loads(proc.stdout)
    assert list(shown) == ["IRMKG_" + name.upper() for name in Settings.model_fields]
    assert all(row["description"] for row in shown.values())  # a new setting comes with what it does
    assert shown["IRMKG_PORT"] == {**shown["IRMKG_PORT"], "value": 8123, "default": 8000, "set": True}
    assert shown["IRMKG_HOST"]["set"] is False and shown["IRMKG_HOST"]["value"] == "127.0.0.1"
    assert shown["IRMKG_SECRET_KEY"]["value"] == "(hidden)"
    assert shown["IRMKG_DATABASE_URL"]["value"] == "postgresql+psycopg://irmkg:***@db.plant/irmkg"
    assert "s3cret-value" not in proc.stdout and "pa55word" not in proc.stdout
