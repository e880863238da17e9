"""The dashboard's filters: parsed from and written back to the URL query, so a view can be shared.

A value that does not parse is dropped with a note the page shows, rather than failing the whole page; so is a
value the page does not use. A value that parses but that nothing in the graph or the history has stays (it
matches nothing) and gets a note too."""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, date, datetime, timedelta
from urllib.parse import urlencode

from app.jobs.service import METHODS, TAG_MAX, OutcomeFilter, as_utc, tag_problem

NAME = re.compile(r"^[A-Za-z0-9_\-]{1,200}$")
FORM_TIME = "%Y-%m-%dT%H:%M"  # what <input type="datetime-local"> shows and sends
PRESETS = {"24 h": timedelta(hours=24), "7 d": timedelta(days=7), "30 d": timedelta(days=30)}
VERSION = re.compile(r"^v?([1-9][0-9]{0,8})$")  # a model version as the charts label it (v3) or bare (3)
# The filter fields with the form's labels and the words for what an unknown value is not.
FIELDS = {"since": "From (UTC)", "until": "Until (UTC)", "method": "Method", "task_category": "Task category",
          "object_class": "Object class", "model_version": "Model version", "failure_reason": "Failure reason",
          "task_instance": "Task instance", "tag": "Tag (work order)", "tries": "Tries"}
# Which tries of a chain of retries the success rates count: the first choices (each task once, as Table 4 of
# the paper and the model's accuracy count them; the default) or every try (each execution once).
TRIES = {"first": "first choices", "every": "every try"}
KNOWN_AS = {"task_category": "a task category", "object_class": "an object class", "model_version": "a model version",
            "failure_reason": "a failure reason of any outcome", "task_instance": "a task instance",
            "tag": "a tag of any job"}
# The outcome filters of the API routes the pages give commands for, as the routes name them.
API_FILTERS = {"/v1/outcomes/export": ("since", "until", "method", "task_category", "object_class", "model_version",
                                       "failure_reason", "task_instance", "tag", "alternative"),
               "/v1/demonstrations": ("since", "until", "method", "task_category", "object_class", "model_version",
                                      "task_instance", "tag")}
# The filters each page applies (the outcomes page: all of them; the demonstrations page: what its route takes).
PAGE_FILTERS = {"/dashboard/learning": ("since", "until"),
                "/dashboard/graph": ("since", "until", "task_category", "object_class"),
                "/dashboard/demonstrations": API_FILTERS["/v1/demonstrations"]}


@dataclass(frozen=True)
class DashboardFilter:
    """What every panel is filtered by: `since` ≤ time < `until` (UTC), method, task category, object class,
    model version (outcomes and jobs of the answers that version gave), failure reason (failed outcomes
    with that reason, and their jobs), task instance (the jobs of that task and their outcomes), tag (the
    jobs submitted with it, e.g. one work order, and their outcomes) and which tries the success rates count
    (`TRIES`: the first choices, or every try of a chain of retries)."""

    since: datetime | None = None
    until: datetime | None = None
    method: str | None = None
    task_category: str | None = None
    object_class: str | None = None
    model_version: int | None = None
    failure_reason: str | None = None
    task_instance: str | None = None
    tag: str | None = None
    tries: str = "first"
    problems: tuple[str, ...] = field(default=(), compare=False)

    @classmethod
    def parse(cls, query: Mapping[str, str]) -> DashboardFilter:
        problems: list[str] = []

        def name(key: str) -> str | None:
            value = (query.get(key) or "").strip()
            if value and not NAME.match(value):
                problems.append(f"{key}: {value!r} is not a name; ignored")
                return None
            return value or None

        since, until = (_moment(query, key, problems, end=key == "until") for key in ("since", "until"))
        if since and until and since >= until:
            problems.append("until is not after since; the time range is ignored")
            since = until = None
        method = name("method")
        if method is not None and method not in METHODS:
            problems.append(f"method: {method!r} is not one of {', '.join(METHODS)}; ignored")
            method = None
        version = None
        raw = (query.get("model_version") or "").strip()
        if raw:
            match = VERSION.match(raw)
            if match:
                version = int(match.group(1))
            else:
                problems.append(f"model_version: {raw!r} is not a model version (1, 2, … or v1, v2, …); ignored")
        tries = (query.get("tries") or "").strip() or "first"
        if tries not in TRIES:
            problems.append(f"tries: {tries!r} is not one of {', '.join(TRIES)}; the first choices are counted")
            tries = "first"
        return cls(since, until, method, name("task_category"), name("object_class"), version, name("failure_reason"),
                   name("task_instance"), _tag(query, problems), tries, tuple(problems))

    def outcomes(self, **extra) -> OutcomeFilter:
        """The filter as the outcome service's (the one /v1/outcomes and /v1/outcomes/summary use): the first
        choices are `alternative=0`; `extra` overrides any field."""
        fields = {"method": self.method, "task_category": self.task_category, "object_class": self.object_class,
                  "model_version": self.model_version, "failure_reason": self.failure_reason,
                  "task_instance": self.task_instance, "tag": self.tag, "since": self.since, "until": self.until,
                  "alternative": 0 if self.tries == "first" else None}
        return OutcomeFilter(**{**fields, **extra})

    def api_query(self, accepts: Collection[str], **extra: str) -> str:
        """`?…` for an API route that takes the outcome filters `accepts` (named as /v1/outcomes names them),
        with this filter's values: times in ISO 8601 (UTC), the first choices as `alternative=0`; `extra` last."""
        values = {"since": self.since and self.since.isoformat(), "until": self.until and self.until.isoformat(),
                  **{k: v for k, v in self.form().items() if k not in ("since", "until", "tries")},
                  "alternative": "0" if self.tries == "first" else None}
        values = {k: v for k, v in values.items() if v and k in accepts}
        return "?" + urlencode({**values, **extra}) if values or extra else ""

    def form(self) -> dict[str, str]:
        """The values the filter form shows (and the query a link carries)."""
        values = {"since": _form_time(self.since), "until": _form_time(self.until), "method": self.method,
                  "task_category": self.task_category, "object_class": self.object_class,
                  "model_version": str(self.model_version) if self.model_version is not None else None,
                  "failure_reason": self.failure_reason, "task_instance": self.task_instance, "tag": self.tag,
                  "tries": self.tries if self.tries != "first" else None}  # the default stays out of links
        return {k: v for k, v in values.items() if v}

    def notes(self, options: Mapping[str, list[str]], path: str) -> list[str]:
        """What the page tells about this filter: the values dropped while parsing, the values the page at
        `path` does not apply, and the values that none of `options` (what the graph and history know) has."""
        notes = list(self.problems)
        used = PAGE_FILTERS.get(path, tuple(FIELDS))
        values = self.form()
        ignored = [k for k in values if k not in used]
        if ignored:
            notes.append(f"{', '.join(f'{k} {values[k]!r}' for k in ignored)}: not used on this page; "
                         "the outcomes page applies it")
        for key, what in KNOWN_AS.items():
            value = values.get(key)
            if key in used and value and value not in options.get(key, ()):
                notes.append(f"{key}: {value!r} is not {what} the graph or the job history knows; nothing matches")
        return notes

    def cleared(self, **keep) -> str:
        """`?…` for this view without any filter, keeping the page's own values."""
        return self.query(**dict.fromkeys(FIELDS), **keep)

    def query(self, **changes) -> str:
        """`?…` for a link to this view, with `changes` applied (None clears a field); '' for no filter."""
        values = {**self.form(), **changes}
        values = {k: v for k, v in values.items() if v}
        return "?" + urlencode(values) if values else ""

    def last(self, span: timedelta, now: datetime | None = None) -> DashboardFilter:
        now = as_utc(now or datetime.now(UTC)).replace(second=0, microsecond=0)
        return replace(self, since=now - span, until=None)

    @property
    def active(self) -> bool:
        return bool(self.form())


def _moment(query: Mapping[str, str], key: str, problems: list[str], *, end: bool) -> datetime | None:
    """A date (`until` then means the end of that day) or an ISO 8601 time; naive times are UTC."""
    raw = (query.get(key) or "").strip()
    if not raw:
        return None
    try:
        if len(raw) == 10:
            day = date.fromisoformat(raw)
            moment = datetime(day.year, day.month, day.day, tzinfo=UTC)
            return moment + timedelta(days=1) if end else moment
        return as_utc(datetime.fromisoformat(raw))  # Python 3.11 reads a trailing Z too
    except ValueError:
        problems.append(f"{key}: {raw!r} is not a date or time (YYYY-MM-DD or YYYY-MM-DDTHH:MM, UTC); ignored")
        return None


def _tag(query: Mapping[str, str], problems: list[str]) -> str | None:
    """A tag as a job takes it (`tag_problem`), stripped of the white space a form adds."""
    value = (query.get("tag") or "").strip()
    if not value:
        return None
    if problem := tag_problem(value):
        shown = f"{value[:40]!r}…" if len(value) > TAG_MAX else repr(value)
        problems.append(f"tag: {shown} {problem}, so no job has it; ignored")
        return None
    return value


def _form_time(moment: datetime | None) -> str | None:
    return as_utc(moment).strftime(FORM_TIME) if moment else None
