"""Jinja2 with autoescape on for every template, and JSON that is safe inside a <script> element."""

from __future__ import annotations

import json
from pathlib import Path

from jinja2 import Environment, FileSystemLoader, StrictUndefined
from markupsafe import Markup
from plotly.utils import PlotlyJSONEncoder

from app.dashboard.filters import FIELDS, TRIES

TEMPLATES = Path(__file__).with_name("templates")
STATIC = Path(__file__).with_name("static")

# In a <script> element only "</script" (and "<!--") end or change the element; escaping every <, > and &
# as a JSON \u escape rules them all out, and U+2028/U+2029 are escaped for old JavaScript parsers.
_SCRIPT_SAFE = str.maketrans({"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"})


def script_json(value: object) -> Markup:
    """`value` as JSON to embed in `<script type="application/json">` (numpy arrays and dates allowed)."""
    text = json.dumps(value, cls=PlotlyJSONEncoder, separators=(",", ":"))
    return Markup(text.translate(_SCRIPT_SAFE))


def _percent(tally: dict | None) -> str:
    if not tally or not tally.get("total"):
        return "—"
    return f"{tally['success'] / tally['total']:.3f} ({tally['success']}/{tally['total']})"


env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=True, undefined=StrictUndefined,
                  trim_blocks=True, lstrip_blocks=True)
env.filters["script_json"] = script_json
env.filters["tally"] = _percent
env.globals["FIELDS"] = FIELDS
env.globals["TRIES"] = TRIES


def render(template: str, **context) -> str:
    return env.get_template(template).render(**context)
