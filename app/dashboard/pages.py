"""What each dashboard page shows: the numbers and figures for one filter, from the domain services and
the dashboard's own queries. No HTTP here; the router renders these dictionaries."""

from __future__ import annotations

import json
from dataclasses import replace
from datetime import timedelta

from app.dashboard import embeddings as fig3
from app.dashboard import figures, queries
from app.dashboard.evidence import describe
from app.dashboard.filters import API_FILTERS, DashboardFilter
from app.db.engine import Database
from app.db.models import utcnow
from app.jobs import service as jobs
from app.jobs.service import METHODS, as_utc
from app.kg import service as kg
from app.kg.schema import GraphSchema
from app.models.serving import Loaded
from app.sessions import demonstrations as demos
from app.sessions import service as sessions_service

NO_VERSION = "no model"  # the x label of outcomes without a model version (methods rule and explicit)


def _by(groups: list[dict], outer: str, inner: str) -> dict[str, dict[str, dict]]:
    """Summary groups as {outer value: {inner value: tally}}, outer values in METHODS order first."""
    out: dict[str, dict[str, dict]] = {}
    for g in groups:
        out.setdefault(str(g["key"][outer]), {})[_label(inner, g["key"][inner])] = g
    return dict(sorted(out.items(), key=lambda kv: (METHODS.index(kv[0]) if kv[0] in METHODS else len(METHODS), kv[0])))


def _label(field: str, value) -> str:
    if field == "model_version":
        return f"v{value}" if value is not None else NO_VERSION
    return "—" if value is None else str(value)


def task_categories(schema: GraphSchema, seen) -> list[str]:
    """The schema's task categories in its order (the paper's Table 4 order), then any others seen."""
    members = list(schema.entity_types["Task_Category"].members or ())
    return members + sorted(set(seen) - set(members))


def outcomes(db: Database, schema: GraphSchema, f: DashboardFilter) -> dict:
    """Table 4 live, success over time, by model version and by the model's confidence, failure reasons —
    each counting the tries `f.tries` says (by default the first choices: each task once, as in the paper) —,
    what retries recovered, the newest work orders (tags), recent jobs."""
    table4 = jobs.summary(db, ["task_category", "method"], f.outcomes())
    per_method = jobs.summary(db, ["method"], f.outcomes())
    by_method = _by(table4["groups"], "method", "task_category")
    categories = [c for c in task_categories(schema, {g["key"]["task_category"] for g in table4["groups"]})
                  if any(c in cells for cells in by_method.values())]
    for g in per_method["groups"]:  # the paper's "Total tasks" row
        by_method[g["key"]["method"]]["Total"] = g
    versions = jobs.summary(db, ["model_version", "method"], f.outcomes())
    by_version = _by(versions["groups"], "method", "model_version")
    version_labels = sorted({label for cells in by_version.values() for label in cells},
                            key=lambda v: (v == NO_VERSION, int(v[1:]) if v != NO_VERSION else 0))
    failures = jobs.summary(db, ["failure_reason", "method"], f.outcomes(success=False))
    by_reason = {m: {r: t["total"] for r, t in cells.items() if t["total"]} for m, cells in  # never tried: no failure
                 _by(failures["groups"], "method", "failure_reason").items()}
    timeline, bucket = figures.over_time(queries.hourly_outcomes(db, f))
    bands = queries.confidence_bands(db, f)
    recent, job_total = queries.recent_jobs(db, f)
    held, held_total = queries.held_jobs(db, f)
    orders, order_total = queries.work_orders(db, f)
    return {
        "overall": per_method["overall"],
        "retries": _retries(db, f, [*categories, "Total"]),
        "methods": list(by_method),
        "table4": [{"category": c, "cells": {m: by_method[m].get(c) for m in by_method}} for c in [*categories, "Total"]]
        if by_method else [],
        "figures": {
            "table4": figures.rate_bars(by_method, [*categories, "Total"], x_title="task category"),
            "timeline": timeline,
            "versions": figures.rate_bars(by_version, version_labels, x_title="model version"),
            "failures": figures.failure_reasons(by_reason),
            "confidence": figures.rate_bars({"irmkg": {b["band"]: b for b in bands}}, [b["band"] for b in bands],
                                            x_title="the model's probability of all three choices"),
        },
        "confidence": bands,
        "bucket": bucket,
        "failure_total": failures["overall"]["total"],
        "jobs": [_job(j) for j in recent],
        "held": [_held(j, schema) for j in held],
        "held_total": held_total,
        "decisions": queries.review_decisions(db, f),
        "job_total": job_total,
        "job_states": queries.job_states(db, f),
        "work_orders": orders,
        "work_order_total": order_total,
        "export": "/v1/outcomes/export" + f.api_query(API_FILTERS["/v1/outcomes/export"]),
    }


def _retries(db: Database, f: DashboardFilter, categories: list[str]) -> list[dict]:
    """Per task category, for method irmkg: the first choices' tally, the tasks that succeeded within their
    retries (a chain succeeds at most once, so its successes are the tasks'), and the tries executed — the
    first choices beside every try, whichever `f.tries` is; empty while no retry matches the filters."""
    if f.method not in (None, "irmkg"):
        return []
    tried = jobs.summary(db, ["task_category", "alternative"], replace(f, method="irmkg", tries="every").outcomes())
    if not any(g["key"]["alternative"] and g["total"] for g in tried["groups"]):
        return []
    first: dict[str, list[int]] = {}
    within: dict[str, list[int]] = {}
    for g in tried["groups"]:
        for category in (g["key"]["task_category"], "Total"):
            for tally in (within, first) if g["key"]["alternative"] == 0 else (within,):
                t = tally.setdefault(category, [0, 0])
                t[0], t[1] = t[0] + g["success"], t[1] + g["total"]
    return [{"category": c, "first": {"success": first[c][0], "total": first[c][1]},
             "within": {"success": within[c][0], "total": first[c][1]}, "tries": within[c][1]}
            for c in categories if first.get(c, (0, 0))[1]]


def demonstrations(db: Database, schema: GraphSchema, f: DashboardFilter) -> dict:
    """What GET /v1/demonstrations answers for the filter (the same `collect`; every try counts, as there:
    parameters that failed on any try of a task are no demonstration), each task with the tries its jobs
    were: the demonstrations with the triples the graph lacks, the tasks the graph holds already, the tasks
    that cannot be used and why; the route's query for the filter."""
    found = demos.collect(db, schema, f.outcomes(alternative=None))
    groups = (found.demonstrations, found.confirmed, found.unused)
    tries = queries.tries_of(db, (j for group in groups for d in group for j in d.jobs))

    def task(name: str, ids: tuple[int, ...]) -> dict:
        known = [tries[i] for i in ids if i in tries]
        first = known[0] if known else None
        return {"task_instance": name, "task_category": first and first.task_category,
                "object_class": first and first.object_class, "object_instance": first and first.object_instance,
                "tries": [{"job": t.job, "alternative": t.alternative, "retry_of": t.retry_of} for t in known]}

    path = "/v1/demonstrations"
    return {
        "demonstrations": [{**task(d.task_instance, d.jobs), "gripper": d.parameters.gripper, "force": d.parameters.force,
                            "component": d.parameters.component, "triples": d.triples} for d in found.demonstrations],
        "held": [{**task(u.task_instance, u.jobs), "reason": u.reason, "confirmed": True} for u in found.confirmed]
        + [{**task(u.task_instance, u.jobs), "reason": u.reason, "confirmed": False} for u in found.unused],
        "confirmed": len(found.confirmed),
        "unused": len(found.unused),
        "triple_total": len(found.triples),
        "fetch": path + f.api_query(API_FILTERS[path], format="tsv"),
    }


def _job(job) -> dict:
    p, o = job.parameters or {}, job.outcome
    setpoint = p.get("setpoint") or {}
    return {
        "id": job.id, "state": job.state, "method": job.method, "task_instance": job.task_instance, "tag": job.tag,
        "task_category": job.task_category, "object_class": job.object_class, "model_version": job.model_version,
        "created_at": as_utc(job.created_at), "gripper": p.get("gripper"), "force": p.get("force"),
        "setpoint": f"{setpoint['value']:g} {setpoint['unit']}" if setpoint.get("value") is not None else None,
        "component": p.get("component"), "last_error": job.last_error,
        "alternative": job.alternative, "retry_of": job.retry_of, "retried_as": job.retried_as,
        "held_reason": job.held_reason, "released_by": job.released_by,
        "overrode": _plan(job.model_parameters) if job.model_parameters else None,
        "outcome": None if o is None else {"success": o.success, "failure_reason": o.failure_reason,
                                           "message": o.message, "evidence": describe(o.evidence), "worker": o.worker},
    }


def _members(schema: GraphSchema, relation: str) -> list[str]:
    return list(schema.entity_types[schema.relation(relation).range].members or [])


def _left(span: timedelta) -> str:
    """How long until a deadline, as a person reads it: "7 h 12 min", "12 min", "under a minute"."""
    minutes = int(span.total_seconds() // 60)
    if minutes < 1:
        return "under a minute"
    return f"{minutes // 60} h {minutes % 60} min" if minutes >= 60 else f"{minutes} min"


def _held(job, schema: GraphSchema) -> dict:
    """A held job as the review panel shows it: the model's plan with its probabilities, why it waits, the
    joint choices its retries would try (if it asked for retries), what a person may choose instead (every
    gripper type and force level; the object's parts as the model named them, else as the job describes
    them), and the release request to send as planned, or with parameters to edit (the model's, to start from)."""
    p = job.parameters or {}
    chosen = {k: p.get(k) for k in ("gripper", "force", "component")}
    parts = list(p.get("component_choices") or {}) or [c["class"] or c["category"] for c in job.description]
    choices = {"gripper": _members(schema, "Which_Gripper"), "force": _members(schema, "Which_Force"),
               "component": list(dict.fromkeys([chosen["component"], *parts]))}
    return {**_job(job), "held_reason": job.held_reason, "probabilities": p.get("probabilities") or {},
            "review_by": as_utc(job.review_by) if job.review_by is not None else None,
            "review_left": _left(as_utc(job.review_by) - utcnow()) if job.review_by is not None else None,
            "alternatives": [{k: a[k] for k in ("gripper", "force", "component", "probability")}
                             for a in (p.get("alternatives") or [])[:3]],
            "release": f"/v1/jobs/{job.id}/release", "choices": choices,
            "release_with": json.dumps({"parameters": chosen})}


def reviewed(db: Database, job_id: int) -> dict | None:
    """What became of a job a person just released or cancelled on the review panel (the notice the page
    shows after the action), read from the database; None for any other job."""
    try:
        job = jobs.get_job(db, job_id)
    except jobs.JobNotFound:
        return None
    if job.released_at is None and job.state != "cancelled":
        return None
    return {**_job(job), "released_at": as_utc(job.released_at) if job.released_at else None}


def _plan(plan: dict) -> str:
    """The model's plan a person's parameters replaced, in a line."""
    return f"{plan.get('gripper')}, {plan.get('force')}, {plan.get('component')} (v{plan.get('model_version')})"


CONTINUAL = (("rem", "REM"), ("heldout_accuracy", "held-out accuracy"),
             ("heldout_accuracy_parent", "held-out accuracy (parent)"), ("earlier_accuracy_after", "earlier accuracy"))


def learning(db: Database, loaded: Loaded | None, f: DashboardFilter) -> dict:
    """Learning sessions in the time range with their loss curves and continual metrics; model versions."""
    sessions = queries.learning_sessions(db, f)
    versions = queries.model_versions(db)
    now = utcnow()
    curves = [(f"session {s.id} ({s.kind})", s.loss_curve) for s in reversed(sessions) if s.loss_curve]
    first = next((v for v in versions if v["session_id"] is None), None)
    if loaded is not None and first is not None and loaded.version == first["version"] and loaded.state.loss_curve \
            and _in_range(f, first["created_at"]):
        curves.insert(0, (f"initial training (v{first['version']})", [list(p) for p in loaded.state.loss_curve]))
    return {
        "sessions": [{"id": s.id, "kind": s.kind, "status": s.status, "note": s.note, "triples": s.triple_count,
                      "progress": s.progress, "model_version": s.model_version, "error": s.error,
                      "left": _left(timedelta(seconds=left)) if (left := sessions_service.seconds_left(s, now)) is not None else None,
                      "created_at": as_utc(s.created_at), "finished_at": as_utc(s.finished_at) if s.finished_at else None,
                      "metrics": [(label, (s.metrics or {}).get(key)) for key, label in CONTINUAL],
                      "activated": (s.metrics or {}).get("activated"),
                      "not_activated_because": (s.metrics or {}).get("not_activated_because")} for s in sessions],
        "versions": [{**v, "created_at": as_utc(v["created_at"]),
                      "metrics": [(label, (v["metrics"] or {}).get(key)) for key, label in CONTINUAL]}
                     for v in reversed(versions)],
        "active_version": loaded.version if loaded else None,
        "figures": {"loss": figures.loss_curves(curves)} if curves else {},
        "continual": CONTINUAL,
    }


def _in_range(f: DashboardFilter, moment) -> bool:
    moment = as_utc(moment)
    return (f.since is None or moment >= f.since) and (f.until is None or moment < f.until)


def graph(db: Database, schema: GraphSchema, loaded: Loaded | None, f: DashboardFilter, view: str = "entities") -> dict:
    """Tables 1–2 (entities by type, triples by relation; what entered in the time range) and Fig. 3 in
    one of `figures.VIEWS`."""
    view = view if view in figures.VIEWS else figures.VIEWS[0]
    stats = kg.graph_stats(db)
    growth = queries.graph_growth(db, f)
    entities = {t: stats["entities"].get(t, 0) for t in schema.entity_types}
    triples = {r: stats["triples"].get(r, 0) for r in schema.relations}
    pictures = fig3.hierarchies(loaded, object_class=f.object_class, task_category=f.task_category) if loaded else []
    return {
        "entity_rows": [{"name": t, "description": e.description, "count": entities[t],
                         "added": growth["entities"].get(t, 0) if growth else None} for t, e in schema.entity_types.items()],
        "relation_rows": [{"name": r, "domain": rel.domain, "range": rel.range, "parameter": rel.parameter,
                           "count": triples[r], "added": growth["triples"].get(r, 0) if growth else None}
                          for r, rel in schema.relations.items()],
        "totals": {"entities": sum(entities.values()), "triples": sum(triples.values())},
        "figures": {
            "entities": figures.counts(entities, x_title="entity type", added=growth and growth["entities"]),
            "triples": figures.counts(triples, x_title="relation", colour="#2a9d3a", added=growth and growth["triples"]),
            **{f"fig3-{h.key}": figures.embeddings(h, view) for h in pictures},
        },
        "pictures": pictures,
        "view": view,
        "pairs_max": fig3.PAIRS_MAX,
        "model_version": loaded.version if loaded else None,
    }
