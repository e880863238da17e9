"""Answering "which gripper, which force, which component" for a task instance or a described task.

Known task instances are ranked directly; anything the model has not trained on — a task instance that
only the graph knows, a new object, a new object class — is folded in first (new embeddings fitted
against the frozen model; the model itself never changes at query time)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from app.db.engine import Database
from app.errors import IrmkgError
from app.kg import views
from app.kg.describe import task_triples
from app.kg.queries import description_from_db
from app.kg.schema import GraphSchema
from app.kg.semantics import TaskSpec
from app.kge.predict import FoldedIn, Ranked
from app.models.serving import Loaded

PARAMETERS = views.PARAMETER_RELATIONS


class UnknownTaskInstance(IrmkgError):
    code = "unknown_task_instance"


class InvalidDescription(IrmkgError):
    code = "invalid_description"


@dataclass
class Prediction:
    task_instance: str
    object_instance: str | None
    answers: dict[str, Ranked]
    model_version: int
    unseen_object: bool
    unseen_task: bool
    folded_in: list[str]
    evidence: list[dict]
    component_categories: dict[str, str]


def check_description(schema: GraphSchema, spec: TaskSpec) -> None:
    problems = []
    for field, type_name, value in [("task", "Task_Category", spec.task)] + [
        (f"object.components[{i}].category", "Component_Category", c.category) for i, c in enumerate(spec.object.components)
    ] + [(f"object.components[{i}].material", "Material_Class", c.material) for i, c in enumerate(spec.object.components)]:
        msg = schema.check_member(type_name, value)
        if msg:
            problems.append(f"{field}: {msg}")
    if not spec.object.components:
        problems.append("object.components: at least one component is needed")
    if problems:
        raise InvalidDescription("the task description does not fit the schema", details=problems)


class PredictionService:
    def __init__(self, db: Database, schema: GraphSchema) -> None:
        self.db, self.schema = db, schema

    def for_task_instance(self, loaded: Loaded, name: str) -> Prediction:
        graph = loaded.state.graph
        if name in graph.entity_id and graph.entity_types[graph.entity_id[name]] == "Task_Instance":
            return self._answer(loaded, name, None, [])
        described = description_from_db(self.db, name)  # the graph may know it though the model predates it
        if not described:
            raise UnknownTaskInstance(f"unknown task instance {name!r}")
        new = [x for x in described if x[0] not in graph.entity_id or x[2] not in graph.entity_id]
        return self._answer(loaded, name, loaded.predictor.fold_in(new), new)

    def for_description(self, loaded: Loaded, spec: TaskSpec) -> Prediction:
        check_description(self.schema, spec)
        known = loaded.state.graph.entity_id
        components = loaded.facts.components
        name, _, new = task_triples(spec, is_known=lambda n: n in known,
                                    component_class_for=lambda *key: components.get(key))
        folded = loaded.predictor.fold_in(new) if new else None
        return self._answer(loaded, name, folded, new)

    def _answer(self, loaded: Loaded, task: str, folded: FoldedIn | None, new: list) -> Prediction:
        source = folded or loaded.predictor
        answers = source.predict(task, PARAMETERS)
        graph = loaded.state.graph
        new_names = folded.new_names if folded else []
        new_types = dict(zip(new_names, folded.new_types)) if folded else {}
        obj = next((t for h, r, t in new if h == task and r == "Include"), None)
        if obj is None:
            include = loaded.predictor.index.out.get((graph.entity_id.get(task, -1), graph.relation_id["Include"]), [])
            obj = graph.entities[include[0]] if include else None
        categories = {**loaded.facts.categories, **{t: h for h, r, t in new if r == "Specify_Component"}}
        return Prediction(
            task_instance=task, object_instance=obj, answers=answers, model_version=loaded.version,
            unseen_object=any(t == "Object_Instance" for t in new_types.values()),
            unseen_task=any(t == "Task_Instance" for t in new_types.values()),
            folded_in=new_names, evidence=self._evidence(loaded, task, folded), component_categories=categories,
        )

    def _evidence(self, loaded: Loaded, task: str, folded: FoldedIn | None, k: int = 3) -> list[dict]:
        """The most similar known task instances (cosine similarity of embeddings) and their parameters."""
        graph = loaded.state.graph
        if folded and task in folded.name_id:
            query, own = folded.rows[folded.name_id[task] - folded.n_known], None
        else:
            own = graph.entity_id[task]
            query = loaded.state.model.entity.detach()[own]
        labelled = loaded.facts.labelled
        return [{"task_instance": name, "similarity": round(sim, 4), **labelled[name]}
                for name, sim in loaded.similar.top(query, k, exclude=own)]


class UnknownEntity(IrmkgError):
    code = "unknown_entity"


def rank_links(loaded: Loaded, schema: GraphSchema, relation: str, *, head: str | None, tail: str | None,
               k: int) -> list[tuple[str, float, float]]:
    """(entity, score, probability) best first: tails of (head, relation, ?) among the relation's range
    type (narrowed like parameter candidates), or heads of (?, relation, tail) among its domain type."""
    rel = schema.relation(relation)
    graph, model = loaded.state.graph, loaded.state.model
    anchor = head if head is not None else tail
    if anchor not in graph.entity_id:
        raise UnknownEntity(f"the model does not know {anchor!r}")
    aid, rid = graph.entity_id[anchor], graph.relation_id[relation]
    entity = model.entity.detach()
    cands = loaded.predictor.index.candidates(aid, relation) if head is not None else graph.ids_of_type(rel.domain).tolist()
    if not cands:
        return []
    c = torch.tensor(cands, dtype=torch.long)
    with torch.no_grad():
        r = model.relation[rid][None, None]
        scores = (model.score_embeddings(entity[aid][None, None], r, entity[c][None]) if head is not None
                  else model.score_embeddings(entity[c][None], r, entity[aid][None, None])).squeeze(0)
    probs = torch.softmax(scores, 0)
    order = torch.argsort(scores, descending=True)[:k].tolist()
    return [(graph.entities[cands[i]], float(scores[i]), float(probs[i])) for i in order]
