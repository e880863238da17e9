"""Predictions: which gripper, which force (with its physical setpoint) and which component."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field, SkipValidation, model_validator
from starlette.concurrency import run_in_threadpool

from app.api.deps import ClientKey, DbDep, ModelDep, SchemaDep
from app.api.idempotency import RESPONSES as IDEMPOTENT, idempotency_key
from app.api.metrics import count_prediction
from app.api.problems import ApiError, Problem, parse_item, problem_of
from app.errors import IrmkgError
from app.kg.schema import GraphSchema
from app.kg.semantics import ComponentSpec, ObjectSpec, TaskSpec
from app.kge.predict import Predictor, Ranked
from app.predictions.service import Prediction, PredictionService, predicted_gripper, rank_links

router = APIRouter(prefix="/v1", tags=["predictions"])
NAME = r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,199}$"


class ComponentIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    category: str = Field(max_length=200, description="Body, Head, Blade, Handle or Lid.", examples=["Body"])
    material: str = Field(max_length=200, description="One of the 11 materials, e.g. Metal, Plastic, Glass.",
                          examples=["Metal"])
    component_class: str | None = Field(default=None, pattern=NAME, description=(
        "A component class, if known; one the graph knows must have the category and material the graph gives it "
        "(409 otherwise)."))


class ObjectIn(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)
    object_class: str = Field(alias="class", pattern=NAME, description="The object's class; a new one is folded in.",
                              examples=["Stepper_Motor"])
    name: str | None = Field(default=None, pattern=NAME, description=(
        "The object instance's name, if it has one. For an instance the graph knows, the description must agree "
        "with the graph (its class; every component one of the instance's, by class or by category and material) "
        "and the graph's own description is used; a contradiction is refused (409)."))
    components: list[ComponentIn] = Field(min_length=1, max_length=8)


class PredictionRequest(BaseModel):
    """Either a known task instance, or a task on an object described by its semantics."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"task_instance": "Grasp_Cross_Saw"},
        {"task": "Lift", "object": {"class": "Stepper_Motor", "components": [
            {"category": "Body", "material": "Metal"}, {"category": "Head", "material": "Metal"}]}},
    ]})
    task_instance: str | None = Field(default=None, pattern=NAME, examples=["Grasp_Cross_Saw"])
    task: str | None = Field(default=None, max_length=200,
                             description="A task category: Grasp, Lift, Open, Pour, Push, Pull, Rotate, Squeeze, Screw.")
    object: ObjectIn | None = None

    @model_validator(mode="after")
    def _one_form(self):
        alone = self.task_instance is not None and self.task is None and self.object is None
        described = self.task_instance is None and self.task is not None and self.object is not None
        if not (alone or described):
            raise ValueError("give either task_instance, or task and object")
        return self

    def spec(self) -> TaskSpec:
        assert self.object is not None and self.task is not None
        comps = tuple(ComponentSpec(c.category, c.material, c.component_class) for c in self.object.components)
        return TaskSpec(self.task, ObjectSpec(self.object.object_class, comps, self.object.name))


class Setpoint(BaseModel):
    value: float = Field(examples=[25.0])
    unit: str = Field(examples=["N"], description="N (jaw force per finger), MPa (pneumatic pressure) or Nm (torque).")


class Alternative(BaseModel):
    name: str
    probability: float
    score: float = Field(description="The model's score, higher is better; for a component its own plus the log "
                                     "odds that tasks of this category take its component category over the object's "
                                     "others (for a folded-in task, plus "
                                     f"{Predictor.VOTE_WEIGHT:g} times the log of its share of a vote of the "
                                     "object's tasks that took what their category usually passes over); for a "
                                     "folded-in task's gripper and force its own plus its labelled "
                                     "sibling tasks' mean, weighted by their odds of agreeing, plus "
                                     f"{Predictor.VOTE_WEIGHT:g} times the log "
                                     "of the candidate's share of a vote: each sibling's odds spread by how often a task "
                                     "of this category took the candidate beside a sibling that took what this one took, "
                                     "and the share of known tasks of its category on its object's materials that "
                                     "took it, as one more sibling at even odds.")
    setpoint: Setpoint | None = None


class ParameterAnswer(BaseModel):
    name: str = Field(description="The chosen gripper type, force level or component class.")
    probability: float = Field(description="Softmax over the candidates of this parameter; for a folded-in task's "
                                           "gripper and force, of the scores divided by the vote's temperature "
                                           f"({Predictor.VOTE_TEMPERATURE:g}), "
                                           "fitted so that on held-out tasks answers given at p are right about p of "
                                           "the time (README, \"How sure it is\").")
    setpoint: Setpoint | None = Field(default=None, description="For the force: its physical value for the chosen gripper.")
    category: str | None = Field(default=None, description="For the component: its category.")
    alternatives: list[Alternative] = Field(description="All candidates, best first.")


class Evidence(BaseModel):
    task_instance: str
    similarity: float
    gripper: str
    force: str
    component: str


class Unseen(BaseModel):
    object: bool = Field(description="The object was not known to the model and was folded in.")
    task: bool = Field(description="The task instance was not known to the model and was folded in.")
    folded_in: list[str] = Field(description="The entities fitted at query time.")


PREDICTION_EXAMPLE = {
    "task_instance": "Lift_Stepper_Motor_BodyMetal_HeadMetal", "object_instance": "Stepper_Motor_BodyMetal_HeadMetal",
    "model_version": 3,
    "gripper": {"name": "Parallel_Jaw_Gripper", "probability": 0.71, "setpoint": None, "category": None, "alternatives": [
        {"name": "Parallel_Jaw_Gripper", "probability": 0.71, "score": 5.2, "setpoint": None},
        {"name": "Hard_Suction_Cup", "probability": 0.18, "score": 3.8, "setpoint": None}]},
    "force": {"name": "Strong", "probability": 0.64, "setpoint": {"value": 35.0, "unit": "N"}, "category": None,
              "alternatives": [{"name": "Strong", "probability": 0.64, "score": 4.9, "setpoint": {"value": 35.0, "unit": "N"}},
                               {"name": "Medium", "probability": 0.30, "score": 4.1, "setpoint": {"value": 25.0, "unit": "N"}}]},
    "component": {"name": "Stepper_Motor_Body", "probability": 0.83, "setpoint": None, "category": "Body",
                  "alternatives": [{"name": "Stepper_Motor_Body", "probability": 0.83, "score": 6.0, "setpoint": None},
                                   {"name": "Motor_Shaft", "probability": 0.17, "score": 4.4, "setpoint": None}]},
    "unseen": {"object": True, "task": True, "folded_in": ["Stepper_Motor_BodyMetal_HeadMetal", "Lift_Stepper_Motor_BodyMetal_HeadMetal"]},
    "evidence": [{"task_instance": "Lift_Stepper_Motor_NEMA23_76", "similarity": 0.93, "gripper": "Parallel_Jaw_Gripper",
                  "force": "Strong", "component": "Stepper_Motor_Body"}],
    "warnings": [],
}


class PredictionResponse(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [PREDICTION_EXAMPLE]})
    task_instance: str
    object_instance: str | None
    model_version: int
    gripper: ParameterAnswer
    force: ParameterAnswer
    component: ParameterAnswer
    unseen: Unseen
    evidence: list[Evidence] = Field(description="The most similar known task instances and their parameters (cf. the paper's Fig. 4).")
    warnings: list[str] = Field(default_factory=list, description=(
        "What the answer extrapolates beyond the graph: a task class no object of this class has (e.g. a Screw on "
        "a plier), an object class the graph does not know. Empty for tasks the graph has seen the like of."))


def _setpoint(schema: GraphSchema, gripper: str, level: str) -> Setpoint | None:
    sp = schema.setpoint(gripper, level)
    return Setpoint(value=sp[0], unit=sp[1]) if sp else None


def _answer(r: Ranked, **extra) -> ParameterAnswer:
    alts = [Alternative(name=n, probability=round(p, 6), score=round(s, 6)) for n, s, p in zip(r.names, r.scores, r.probabilities)]
    return ParameterAnswer(name=r.names[0], probability=round(r.probabilities[0], 6), alternatives=alts, **extra)


def render(schema: GraphSchema, p: Prediction) -> PredictionResponse:
    grip, force, comp = (p.answers[k] for k in ("Which_Gripper", "Which_Force", "Which_Component"))
    if not (grip.names and force.names and comp.names):
        raise IrmkgError(f"the model has no candidates for {p.task_instance}")
    force_answer = _answer(force, setpoint=_setpoint(schema, grip.names[0], force.names[0]))
    for alt in force_answer.alternatives:
        alt.setpoint = _setpoint(schema, grip.names[0], alt.name)
    return PredictionResponse(
        task_instance=p.task_instance, object_instance=p.object_instance, model_version=p.model_version,
        gripper=_answer(grip), force=force_answer,
        component=_answer(comp, category=p.component_categories.get(comp.names[0])),
        unseen=Unseen(object=p.unseen_object, task=p.unseen_task, folded_in=p.folded_in),
        evidence=[Evidence(**e) for e in p.evidence], warnings=p.warnings,
    )


def predict_one(request: Request, db, schema, loaded, body: PredictionRequest) -> PredictionResponse:
    service = PredictionService(db, schema)
    p = service.for_task_instance(loaded, body.task_instance) if body.task_instance else service.for_description(loaded, body.spec())
    return render(schema, p)


@router.post("/predictions", response_model=PredictionResponse, summary="Predict gripper, force and component")
async def predict(body: PredictionRequest, request: Request, loaded: ModelDep, _: ClientKey):
    """For a task on an object: which end effector to mount, how hard to grip (level and the physical
    setpoint for that gripper: 15/25/35 N jaw force, 1.0/1.5/2.0 MPa pressure, 3/5/8 Nm torque) and which
    component of the object to grasp, each with its probability and the ranked alternatives.

    Send a known `task_instance`, or a `task` and an `object` described by class and components (category
    and material). Objects and classes the model has never seen are folded in at query time (`unseen`);
    `evidence` lists the most similar known task instances and their parameters."""
    # The database and the schema straight from the app, not as dependencies: a memoised answer needs
    # neither, and each dependency costs the hottest route a resolution step.
    db, schema = request.app.state.db, request.app.state.schema
    if body.task_instance is not None and body.task_instance in loaded.state.graph.entity_id:
        # A known task's answer is a pure function of the model version: computed on its first request
        # (~0.2 ms of tensor work, on the loop: cheaper than a thread hop), then served from the version's memo.
        memo = loaded.answers if request.app.state.settings.prediction_memo else {}
        if (content := memo.get(body.task_instance)) is None:
            content = predict_one(request, db, schema, loaded, body).model_dump_json(by_alias=True).encode()
            memo[body.task_instance] = content
        count_prediction(request, "known")
        return Response(content, media_type="application/json")
    if body.task_instance is None:
        # A described task: the fold-in is solved in closed form (~0.5 ms) and reads no database — on the loop,
        # like a known task; a thread hop would cost more, and CPU-bound threads queue for the GIL.
        answer = predict_one(request, db, schema, loaded, body)
    else:  # a task instance the model predates: its description comes from the database
        answer = await run_in_threadpool(predict_one, request, db, schema, loaded, body)
    count_prediction(request, "folded_in" if answer.unseen.folded_in else "known")
    # Serialised here, like the memo's answers: FastAPI would validate the finished model once more.
    return Response(answer.model_dump_json(by_alias=True).encode(), media_type="application/json")


class BatchRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    # Items are validated one by one in the route: an invalid one fails alone (the envelope is checked here).
    items: list[SkipValidation[PredictionRequest]] = Field(min_length=1, description="Up to 500 prediction requests.")


class BatchItem(BaseModel):
    index: int
    ok: bool
    prediction: PredictionResponse | None = None
    error: Problem | None = Field(default=None, description="The problem a single prediction would answer with.")


class BatchResponse(BaseModel):
    model_version: int
    items: list[BatchItem]


@router.post("/predictions:batch", response_model=BatchResponse, summary="Predict for many tasks at once",
             dependencies=[Depends(idempotency_key)], responses=IDEMPOTENT)
def predict_batch(body: BatchRequest, request: Request, db: DbDep, schema: SchemaDep, loaded: ModelDep, _: ClientKey):
    """Up to 500 prediction requests in one call, all answered by the same model version. Each item is
    answered or fails on its own (`ok`, and `error` with the problem a single prediction would get, an
    item that does not match the schema included); only the envelope (a list of 1 to 500 items) fails the
    whole request."""
    limit = request.app.state.settings.batch_max_items
    if len(body.items) > limit:
        raise ApiError(413, "payload_too_large", f"a batch holds at most {limit} items, this one {len(body.items)}")
    out = []
    for i, raw in enumerate(body.items):
        item = parse_item(PredictionRequest, raw, i, request)
        if isinstance(item, Problem):
            out.append(BatchItem(index=i, ok=False, error=item))
            continue
        try:
            out.append(BatchItem(index=i, ok=True, prediction=predict_one(request, db, schema, loaded, item)))
        except IrmkgError as exc:
            out.append(BatchItem(index=i, ok=False, error=problem_of(exc, request)))
    count_prediction(request, "batch", sum(item.ok for item in out))
    return BatchResponse(model_version=loaded.version, items=out)


class Link(BaseModel):
    entity: str
    score: float
    probability: float
    setpoint: Setpoint | None = Field(default=None, description=(
        "Which_Force only: the force level's physical value on the gripper the model ranks first for the task "
        "instance (the head, or this entity when ranking heads), as predictions give it; null otherwise."))


class LinksResponse(BaseModel):
    model_version: int
    head: str | None
    relation: str
    tail: str | None
    items: list[Link]


@router.get("/links", response_model=LinksResponse, summary="Generic link prediction")
def links(loaded: ModelDep, schema: SchemaDep, _: ClientKey,
          relation: Annotated[str, Query(max_length=200, examples=["Which_Gripper"])],
          head: Annotated[str | None, Query(max_length=200, examples=["Grasp_Cross_Saw"])] = None,
          tail: Annotated[str | None, Query(max_length=200)] = None, k: Annotated[int, Query(ge=1, le=100)] = 5):
    """Rank tails for (`head`, `relation`, ?) or heads for (?, `relation`, `tail`) among entities of the
    relation's range or domain type (for Which_Component: the components of the task's object); a
    Which_Force answer carries each level's `setpoint` (N, MPa or Nm) on the task's predicted gripper. A head
    outside the relation's domain type, or a tail outside its range type, is refused (422
    `schema_violation`, naming the types)."""
    if (head is None) == (tail is None):
        raise ApiError(422, "invalid_request", "give exactly one of head and tail")
    ranked = rank_links(loaded, schema, relation, head=head, tail=tail, k=k)

    def setpoint(entity: str) -> Setpoint | None:
        if relation != "Which_Force":
            return None
        task, level = (head, entity) if head is not None else (entity, tail)
        gripper = predicted_gripper(loaded, task)
        return _setpoint(schema, gripper, level) if gripper else None

    return LinksResponse(model_version=loaded.version, head=head, relation=relation, tail=tail,
                         items=[Link(entity=n, score=s, probability=p, setpoint=setpoint(n)) for n, s, p in ranked])
