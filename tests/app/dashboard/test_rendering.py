"""JSON embedded in pages cannot end its <script> element; evidence reads with units; time buckets."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta

from app.dashboard import figures
from app.dashboard.evidence import describe
from app.dashboard.queries import HourTally
from app.dashboard.render import env, script_json

XSS = "</script><script>alert(1)</script>"


def test_script_json_escapes_every_character_that_could_end_or_change_a_script_element():
    value = {"name": XSS, "comment": "<!-- & -->", "separators": "\u2028\u2029"}
    text = str(script_json(value))
    assert not set(text) & set("<>&\u2028\u2029")
    assert json.loads(text) == value


def test_templates_escape_by_default():
    assert env.from_string("{{ x }}").render(x=XSS) == "&lt;/script&gt;&lt;script&gt;alert(1)&lt;/script&gt;"


def test_evidence_reads_with_the_units_its_keys_name():
    assert describe({"lift_height_m": 0.1234, "tilt_deg": 1.5, "peak_contact_force_N": {"Saw_Handle": 24.8, "Saw_Blade": 0.0},
                     "torque_limit_Nm": 5, "pressure_MPa": 1.5, "sim_time_s": 2.4, "steps": 1200, "seal": "sealed",
                     "setpoint": {"value": 25.0, "unit": "N"}, "none_setpoint": {"value": None, "unit": None},
                     "real_time_factor": None, "ok": True}) == [
        ("lift height", "0.1234 m"), ("tilt", "1.5°"), ("peak contact force", "Saw_Handle 24.8 N, Saw_Blade 0 N"),
        ("torque limit", "5 Nm"), ("pressure", "1.5 MPa"), ("sim time", "2.4 s"), ("steps", "1200"), ("seal", "sealed"),
        ("setpoint", "25 N"), ("none setpoint", "—"), ("real time factor", "—"), ("ok", "yes")]


def test_success_over_time_counts_each_hour_per_method_and_each_day_beyond_two_days():
    t0 = datetime(2026, 3, 1, 8, tzinfo=UTC)
    hours = [HourTally(t0, "irmkg", 1, 2), HourTally(t0, "rule", 0, 1), HourTally(t0 + timedelta(hours=1), "irmkg", 1, 1)]
    fig, bucket = figures.over_time(hours)
    assert bucket == "hour"
    irmkg, rule = fig["data"]
    assert irmkg["x"] == ["2026-03-01T08:00:00+00:00", "2026-03-01T09:00:00+00:00"] and irmkg["y"] == [50.0, 100.0]
    assert irmkg["customdata"] == [[1, 2], [1, 1]] and rule["y"] == [0.0]
    fig, bucket = figures.over_time([*hours, HourTally(t0 + timedelta(days=3), "rule", 3, 4)])
    irmkg, rule = fig["data"]
    assert bucket == "day" and irmkg["x"] == ["2026-03-01T00:00:00+00:00"] and irmkg["customdata"] == [[2, 3]]
    assert rule["x"] == ["2026-03-01T00:00:00+00:00", "2026-03-04T00:00:00+00:00"] and rule["customdata"] == [[0, 1], [3, 4]]
