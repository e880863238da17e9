"""The outcome history as CSV (RFC 4180): one row per outcome with the job's task, parameters and the
measured evidence, units in the column names. Text cells that a spreadsheet would run as a formula
(starting with = + - @, tab or CR) are prefixed with a single quote."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterator

from sqlalchemy import select

from app.db.engine import Database
from app.db.models import Job, Outcome
from app.jobs.service import OutcomeFilter, as_utc

# Evidence keys the sim worker measures, by task; units are in the names (m, deg, N, Nm, s).
EVIDENCE = ("lift_height_m", "slip_m", "hold_drift_m", "tilt_deg", "displacement_m", "drift_m", "turn_deg", "yaw_change_deg",
            "screw_turn_deg", "lid_raise_m", "lid_angle_deg", "compression_m", "finger_force_N", "suction_force_N",
            "torque_limit_Nm", "seal", "seed", "sim_time_s", "steps", "wall_time_s")
SETPOINT_UNITS = ("N", "MPa", "Nm")
COLUMNS = ("outcome_id", "job_id", "recorded_at_utc", "method", "task_category", "task_instance", "object_instance",
           "object_class", "model_version", "tag", "gripper", "force_level",
           *(f"setpoint_{u}" for u in SETPOINT_UNITS), "component", "component_category", "success", "failure_reason",
           "message", "worker", "attempt", "alternative", *EVIDENCE, "peak_force_N", "peak_force_component", "evidence_json")
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
PAGE = 500


def safe_cell(value) -> str | int | float:
    """A cell as written: numbers as they are; text defused if a spreadsheet would evaluate it."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return ""  # an outcome stored before evidence had to be finite: not a number a spreadsheet can read
    if isinstance(value, int | float):
        return value
    text = str(value)
    return "'" + text if text.startswith(FORMULA_STARTS) else text


def _finite(value):
    """JSON-able evidence with NaN and infinities (only in outcomes stored before they were refused) as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def _row(o: Outcome, task_instance: str, object_instance: str | None, parameters: dict) -> list:
    ev = o.evidence or {}
    setpoint = parameters.get("setpoint") or {}
    peaks = ev.get("peak_contact_force_N") if isinstance(ev.get("peak_contact_force_N"), dict) else {}
    peak_component = max(peaks, key=lambda k: peaks[k] or 0) if peaks else None
    values = {
        "outcome_id": o.id, "job_id": o.job_id, "recorded_at_utc": as_utc(o.created_at).strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
        "method": o.method, "task_category": o.task_category, "task_instance": task_instance,
        "object_instance": object_instance, "object_class": o.object_class, "model_version": o.model_version, "tag": o.tag,
        "gripper": parameters.get("gripper"), "force_level": parameters.get("force"),
        **{f"setpoint_{u}": setpoint.get("value") if setpoint.get("unit") == u else None for u in SETPOINT_UNITS},
        "component": parameters.get("component"), "component_category": parameters.get("component_category"),
        "success": o.success, "failure_reason": o.failure_reason, "message": o.message, "worker": o.worker,
        "attempt": o.attempt, "alternative": o.alternative, **{k: ev.get(k) for k in EVIDENCE},
        "peak_force_N": peaks[peak_component] if peak_component else None, "peak_force_component": peak_component,
        "evidence_json": json.dumps(_finite(ev), sort_keys=True, separators=(",", ":"), allow_nan=False) if ev else None,
    }
    return [safe_cell(values[c]) for c in COLUMNS]


def outcome_csv(db: Database, filters: OutcomeFilter = OutcomeFilter()) -> Iterator[str]:
    """The CSV text in chunks (a header line, then a page of rows at a time, oldest first), each page read
    in its own short transaction so a long download never holds the database."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\r\n")

    def flush() -> str:
        text = buffer.getvalue()
        buffer.seek(0)
        buffer.truncate()
        return text

    writer.writerow(COLUMNS)
    yield flush()
    after = 0
    while True:
        with db.read() as session:
            rows = session.execute(
                select(Outcome, Job.task_instance, Job.object_instance, Job.parameters).join(Job, Outcome.job_id == Job.id)
                .where(*filters.where(), Outcome.id > after).order_by(Outcome.id).limit(PAGE)).all()
        if not rows:
            return
        for outcome, task_instance, object_instance, parameters in rows:
            writer.writerow(_row(outcome, task_instance, object_instance, parameters or {}))
        after = rows[-1][0].id
        yield flush()
