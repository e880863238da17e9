"""A worker's evidence as label and value with units, from the key's unit suffix (lift_height_m → m)."""

from __future__ import annotations

# Longest suffix first, so `_Nm` is not read as `_m`.
UNITS = (("_Nm", "Nm"), ("_MPa", "MPa"), ("_deg", "°"), ("_kg", "kg"), ("_N", "N"), ("_m", "m"), ("_s", "s"))


def _number(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _value(value: object, unit: str) -> str:
    suffix = f" {unit}" if unit and unit != "°" else unit
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float):
        return _number(value) + suffix
    if isinstance(value, dict):
        if set(value) == {"value", "unit"}:  # a setpoint: {"value": 25.0, "unit": "N"}
            return "—" if value["value"] is None else _value(value["value"], str(value["unit"] or ""))
        return ", ".join(f"{k} {_value(v, unit)}" for k, v in value.items()) or "—"
    if isinstance(value, list):
        return ", ".join(_value(v, unit) for v in value) or "—"
    return "—" if value is None else str(value)


def describe(evidence: dict) -> list[tuple[str, str]]:
    """[(label, value with unit)] in the worker's order, e.g. ("lift height", "0.12 m")."""
    out = []
    for key, value in (evidence or {}).items():
        suffix, unit = next(((s, u) for s, u in UNITS if key.endswith(s)), ("", ""))
        out.append((key[: len(key) - len(suffix)].replace("_", " "), _value(value, unit)))
    return out
