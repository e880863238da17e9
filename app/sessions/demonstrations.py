"""Successful simulation outcomes as new demonstrations for a learning session.

A task the robot did in the simulator — success decided from the simulated state — with some gripper, force
and component is evidence that those parameters work (DESIGN.md: "successful sim outcomes are natural new
demonstrations for a later session"). `collect` turns the outcome history into the triples an upload needs,
per task instance:

- the parameters that succeeded every time they were tried on it (the most often, if several did; a tie is
  left to the knowledge engineer), never parameters that also failed there — an outcome's placement jitter
  or a marginal grip can make one success luck;
- for a task or an object the graph does not hold (a job on a described object), its description: task
  class, object class, components with categories and materials, named as the prediction that planned the
  job named them (`describe.task_triples`);
- only what the graph lacks: a task instance the graph already holds with the same parameters is
  `confirmed`; one it holds with other parameters is left out with the difference (replacing them is the
  engineer's decision: an upload with `replace=true`).

Every demonstration passes the upload's own checks (`validate_triples`) against the graph; one that does not is
left out with the checks' words. Nothing is written: the engineer reviews the triples and uploads them
(`POST /v1/sessions`), which starts the session."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from sqlalchemy import select
from sqlalchemy.orm import raiseload

from app.db.engine import Database
from app.db.models import Job, Outcome
from app.errors import SchemaViolation
from app.jobs.service import OutcomeFilter, task_spec
from app.kg import repository as repo
from app.kg.describe import Triple, task_triples
from app.kg.schema import GraphSchema
from app.kg.semantics import Parameters
from app.kg.service import validate_triples
from app.kg.triples_io import SourcedTriple
from app.kg.views import PARAMETER_RELATIONS

@dataclass(frozen=True)
class Demonstration:
    task_instance: str
    parameters: Parameters
    jobs: tuple[int, ...]  # the successful jobs with these parameters
    triples: tuple[Triple, ...]  # what the graph lacks: the description if it is new, and the parameters


@dataclass(frozen=True)
class Unused:
    task_instance: str
    jobs: tuple[int, ...]
    reason: str


@dataclass
class Collected:
    demonstrations: list[Demonstration] = field(default_factory=list)
    confirmed: list[Unused] = field(default_factory=list)  # the graph holds these parameters already
    unused: list[Unused] = field(default_factory=list)

    @property
    def triples(self) -> list[Triple]:
        """Every demonstration's triples once, in order (two tasks on one new object share its description)."""
        return list(dict.fromkeys(t for d in self.demonstrations for t in d.triples))


@dataclass
class _Tried:
    """One task instance's outcomes under one parameter set: the ids of its jobs that succeeded and failed."""

    succeeded: list[int] = field(default_factory=list)
    failed: list[int] = field(default_factory=list)


# A job's parameters as their JSON paths: only these leave the database for every outcome (a whole job's
# parameters hold up to 24 alternatives; decoding 50,000 of them took 10 of 11 s).
CHOSEN = tuple(Job.parameters[k].as_string() for k in ("gripper", "force", "component"))
IN_CHUNK = 500  # ids per IN (…)


def _said(p: Parameters) -> str:
    return f"{p.gripper} at {p.force} on {p.component}"


def _jobs(session, ids: Sequence[int]) -> dict[int, Job]:
    """The jobs `ids` by id, without their outcomes."""
    found: dict[int, Job] = {}
    for start in range(0, len(ids), IN_CHUNK):
        found.update((j.id, j) for j in session.scalars(select(Job).options(raiseload(Job.outcome))
                                                        .where(Job.id.in_(ids[start:start + IN_CHUNK]))))
    return found


def collect(db: Database, schema: GraphSchema, filters: OutcomeFilter = OutcomeFilter()) -> Collected:
    """The demonstrations in the outcomes `filters` admits (their success and failure-reason fields are
    ignored: both successes and failures decide; tasks never tried do not count)."""
    filters = replace(filters, success=None, failure_reason=None, tried_only=True)
    with db.read() as session:
        rows = session.execute(select(Job.id, Job.task_instance, *CHOSEN, Outcome.success)
                               .join(Outcome, Outcome.job_id == Job.id).where(*filters.where()).order_by(Job.id)).all()
        tried: dict[str, dict[Parameters, _Tried]] = defaultdict(lambda: defaultdict(_Tried))
        for job_id, task, gripper, force, component, success in rows:
            entry = tried[task][Parameters(gripper, force, component)]
            (entry.succeeded.append(job_id) if success else entry.failed.append(job_id))
        out = Collected()
        chosen: dict[str, tuple[Parameters, list[int]]] = {}
        for task, by_parameters in tried.items():
            clean = sorted(((p, t.succeeded) for p, t in by_parameters.items() if t.succeeded and not t.failed),
                           key=lambda pj: -len(pj[1]))
            succeeded = [j for t in by_parameters.values() for j in t.succeeded]
            if not succeeded:
                continue  # nothing to learn from failures alone
            if not clean:
                out.unused.append(Unused(task, tuple(succeeded), "; ".join(
                    f"{_said(p)} succeeded {len(t.succeeded)}×, failed {len(t.failed)}× (jobs {', '.join(map(str, t.failed))})"
                    for p, t in by_parameters.items() if t.succeeded) + ": no parameters that always worked"))
            elif len(clean) > 1 and len(clean[0][1]) == len(clean[1][1]):
                tied = [pj for pj in clean if len(pj[1]) == len(clean[0][1])]
                out.unused.append(Unused(task, tuple(j for _, js in tied for j in js), "ambiguous: " + " and ".join(
                    f"{_said(p)} (jobs {', '.join(map(str, js))})" for p, js in tied) + " each always succeeded"))
            else:
                chosen[task] = clean[0]
        graph = _Graph(session)
        held = {r: graph.neighbours(r, chosen) for r in PARAMETER_RELATIONS}
        described = graph.neighbours("Include", chosen)
        newest = _jobs(session, [ids[-1] for _, ids in chosen.values()])  # each task's newest success speaks for it
        # The known objects' components and their categories, asked for all tasks at once (`_component` asks per
        # task; one query each took 0.75 s of a 1.9 s page over 50,000 jobs).
        parts = graph.neighbours("Is_Component_Of", {min(objs) for objs in described.values()}, inverse=True)
        graph.neighbours("Specify_Component", {c for cs in parts.values() for c in cs}, inverse=True)
        candidates = [d for task, (params, ids) in chosen.items()
                      if (d := _demonstration(graph, task, params, tuple(ids), newest[ids[-1]],
                                              {r: held[r].get(task, set()) for r in held},
                                              min(described[task]) if task in described else None, out))]
        out.demonstrations = _checked(schema, graph, candidates, out)
    return out


def _checked(schema: GraphSchema, graph: _Graph, candidates: list[Demonstration], out: Collected) -> list[Demonstration]:
    """The candidates the upload's checks accept: all of them together (one check, the common case), else each
    alone, the refused ones listed in `out.unused` with the checks' words."""
    def refusal(triples) -> str | None:
        try:
            batch = validate_triples(schema, [SourcedTriple(*t, line=None) for t in triples], graph)
        except SchemaViolation as exc:
            return "; ".join(exc.details or [str(exc)])
        return "; ".join(batch.conflicts) or None

    if not candidates or refusal(dict.fromkeys(t for d in candidates for t in d.triples)) is None:
        return candidates
    accepted = []
    for d in candidates:
        if (why := refusal(d.triples)) is None:
            accepted.append(d)
        else:
            out.unused.append(Unused(d.task_instance, d.jobs, why))
    if accepted and (why := refusal(dict.fromkeys(t for d in accepted for t in d.triples))) is not None:
        out.unused += [Unused(d.task_instance, d.jobs, f"contradicts another demonstration: {why}") for d in accepted]
        return []
    return accepted


def _demonstration(graph: _Graph, task: str, params: Parameters, ids: tuple[int, ...], job: Job,
                   held: dict[str, set[str]], described: str | None, out: Collected) -> Demonstration | None:
    """`task`'s demonstration, not yet checked: what the graph lacks of it (or None, saying why in `out`).
    `ids`: the jobs that succeeded with `params`, `job` the newest of them; `described`: the object the
    graph's Include gives the task, if the graph holds the task."""
    if described:
        obj, description = described, []
    else:  # a task the graph does not hold: describe it as the job's prediction did
        spec = task_spec(job, task)
        _, obj, description = task_triples(spec, is_known=graph.known,
                                           component_class_for=graph.component_classes(spec.object.object_class))
    component = _component(graph, obj, description, job)
    if component is None:
        out.unused.append(Unused(task, ids, f"which of {obj}'s components {params.component!r} is cannot be told"))
        return None
    params = replace(params, component=component)
    wanted = dict(zip(PARAMETER_RELATIONS, (params.gripper, params.force, params.component)))
    other = [f"{r} {', '.join(sorted(held[r]))} where the robot succeeded with {v}" for r, v in wanted.items()
             if held[r] and v not in held[r]]
    if other:
        out.unused.append(Unused(task, ids, "the graph holds " + "; ".join(other)
                                 + " (upload with replace=true to change it)"))
        return None
    new = [(task, r, v) for r, v in wanted.items() if not held[r]]
    if not new:
        out.confirmed.append(Unused(task, ids, f"the graph holds {_said(params)} already"))
        return None
    return Demonstration(task, params, ids, tuple(description + new))


class _Graph(repo.StoredGraph):
    """The stored graph, each question asked once: also which names it knows and, per object class, which
    component class it has of each kind."""

    def __init__(self, session) -> None:
        super().__init__(session)
        self._known: dict[str, bool] = {}
        self._kinds: dict[str, dict[tuple[str, str, str], str]] = {}

    def known(self, name: str) -> bool:
        if name not in self._known:
            self._known[name] = bool(self.types_of([name]))
        return self._known[name]

    def component_classes(self, object_class: str) -> Callable[[str, str, str], str | None]:
        """(object class, category, material) → the graph's component class of that kind on objects of that
        class (the first by name), as the model's facts reuse one for a described object (`serving.Facts`)."""
        if object_class not in self._kinds:
            instances = self.neighbours("Instantiate_Object", [object_class]).get(object_class, set())
            parts = {c for cs in self.neighbours("Is_Component_Of", instances, inverse=True).values() for c in cs}
            category = self.neighbours("Specify_Component", parts, inverse=True)
            material = self.neighbours("Make", parts, inverse=True)
            found: dict[tuple[str, str, str], str] = {}
            for c in sorted(parts):
                for cat in category.get(c, ()):
                    for mat in material.get(c, ()):
                        found.setdefault((object_class, cat, mat), c)
            self._kinds[object_class] = found
        return lambda *key: self._kinds[object_class].get(key)


def _component(graph: _Graph, obj: str, description: list[Triple], job: Job) -> str | None:
    """The object's component the job took, by class or, failing that, by its category (if only one has it)."""
    p = job.parameters
    mine = [h for h, r, t in description if r == "Is_Component_Of" and t == obj]
    if not mine:  # a known object: its components are the graph's
        mine = sorted(graph.neighbours("Is_Component_Of", [obj], inverse=True).get(obj, set()))
    if p["component"] in mine:
        return p["component"]
    categories = {h: t for h, r, t in description if r == "Specify_Component"}
    for c, cats in graph.neighbours("Specify_Component", [c for c in mine if c not in categories], inverse=True).items():
        categories[c] = next(iter(cats))
    wanted = p.get("component_category") or p["component"]
    same = [c for c in mine if categories.get(c) == wanted]
    return same[0] if len(same) == 1 else None
