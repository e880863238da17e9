"""Successful simulation outcomes as the triples of a new upload (`app.sessions.demonstrations`)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi.responses import PlainTextResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

from app.api.deps import AdminKey, DbDep, SchemaDep
from app.api.problems import check_closed
from app.api.routers.jobs import Method, task_categories
from app.api.routers.sessions import TripleIn
from app.jobs.service import OutcomeFilter
from app.sessions import demonstrations as demos

router = APIRouter(prefix="/v1/demonstrations", tags=["learning sessions"])


class DemonstrationOut(BaseModel):
    task_instance: str
    gripper: str
    force: str
    component: str
    jobs: list[int] = Field(description="The successful jobs with these parameters.")
    new_triples: int = Field(description="Triples of this task the graph lacks (its description if new, parameters).")


class UnusedOut(BaseModel):
    task_instance: str
    jobs: list[int]
    reason: str


EXAMPLE = {
    "triples": [{"head": "Lift_Stepper_Motor_NEMA34", "relation": "Which_Gripper", "tail": "Hard_Suction_Cup"}],
    "demonstrations": [{"task_instance": "Lift_Stepper_Motor_NEMA34", "gripper": "Hard_Suction_Cup", "force": "Medium",
                        "component": "Stepper_Motor_NEMA34_Body_Metal", "jobs": [41, 57], "new_triples": 11}],
    "confirmed": [{"task_instance": "Lift_Plier_1", "jobs": [3], "reason": "the graph holds Parallel_Jaw_Gripper at "
                   "Medium on Plier_Handle already"}],
    "unused": [{"task_instance": "Grasp_Coolant_Bottle_2L", "jobs": [44], "reason": "Soft_Gripper at Medium on "
                "Coolant_Bottle_2L_Body_Plastic succeeded 1×, failed 1× (jobs 45): no parameters that always worked"}],
}


class DemonstrationsOut(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [EXAMPLE]})
    triples: list[TripleIn] = Field(description="The upload: POST {\"triples\": …} to /v1/sessions as it is.")
    demonstrations: list[DemonstrationOut]
    confirmed: list[UnusedOut] = Field(description="Tasks the graph already holds with the parameters that worked.")
    unused: list[UnusedOut] = Field(description="Tasks that succeeded but cannot be used, and why.")


def _out(found: demos.Collected) -> DemonstrationsOut:
    def unused(u: demos.Unused) -> UnusedOut:
        return UnusedOut(task_instance=u.task_instance, jobs=list(u.jobs), reason=u.reason)
    return DemonstrationsOut(
        triples=[TripleIn(head=h, relation=r, tail=t) for h, r, t in found.triples],
        demonstrations=[DemonstrationOut(task_instance=d.task_instance, gripper=d.parameters.gripper, force=d.parameters.force,
                                         component=d.parameters.component, jobs=list(d.jobs), new_triples=len(d.triples))
                        for d in found.demonstrations],
        confirmed=[unused(u) for u in found.confirmed], unused=[unused(u) for u in found.unused])


def _tsv(found: demos.Collected) -> str:
    """An upload file: each demonstration's new triples under a comment naming its jobs."""
    lines, written = ["head\trelation\ttail"], set()
    for d in found.demonstrations:
        lines.append(f"# {d.task_instance}: {d.parameters.gripper} at {d.parameters.force} on {d.parameters.component}, "
                     f"succeeded in jobs {', '.join(map(str, d.jobs))}")
        lines += ["\t".join(t) for t in d.triples if not (t in written or written.add(t))]
    return "\n".join(lines) + "\n"


@router.get("", response_model=DemonstrationsOut, summary="Successful outcomes as triples to upload",
            responses={200: {"content": {"text/tab-separated-values": {"example": "head\trelation\ttail\n# Lift_Stepper_"
                                                                        "Motor_NEMA34: …\n"}}}})
async def demonstrations(
    db: DbDep, schema: SchemaDep, _: AdminKey,
    method: Method | None = None, task_category: str | None = None, model_version: int | None = None,
    object_class: Annotated[str | None, Query(max_length=200)] = None,
    tag: Annotated[str | None, Query(max_length=200)] = None,
    task_instance: Annotated[str | None, Query(max_length=200)] = None,
    since: Annotated[datetime | None, Query(description="Recorded at or after (ISO 8601; naive = UTC).")] = None,
    until: Annotated[datetime | None, Query(description="Recorded before (ISO 8601; naive = UTC).")] = None,
    format: Literal["json", "tsv"] = "json",
):
    """What the robot's successes in simulation would teach the graph, for the knowledge engineer to review
    and upload (`POST /v1/sessions`; nothing is written here). Per task instance, over the outcomes the
    filters admit: the parameters that succeeded every time they were tried on it (the most often, if
    several did; a tie is reported, not chosen) — never parameters that also failed there — and, for a task
    on an object the graph does not hold, the object's and the task's description as the job's prediction
    named them. Tasks the graph already holds with those parameters are `confirmed`; tasks it holds with
    other parameters, or whose triples the upload's checks refuse, are `unused`, with the reason. `format=tsv`
    gives the triples as an upload file, each task's under a comment naming its jobs."""
    check_closed("task_category", task_category, task_categories(schema), "a task category")
    filters = OutcomeFilter(method=method, task_category=task_category, model_version=model_version,
                            object_class=object_class, tag=tag, task_instance=task_instance, since=since, until=until)
    found = await run_in_threadpool(demos.collect, db, schema, filters)
    if format == "tsv":
        return PlainTextResponse(_tsv(found), media_type="text/tab-separated-values")
    return _out(found)
