"""Answering "which gripper, which force, which component" for a task instance or a described task.

Known task instances are ranked directly; anything the model has not trained on — a task instance that
only the graph knows, a new object, a new object class — is folded in first (new embeddings fitted
against the frozen model; the model itself never changes at query time)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import torch

from app.db.engine import Database
from app.errors import IrmkgError, SchemaViolation, did_you_mean, shown
from app.kg import repository as repo
from app.kg import views
from app.kg.describe import task_triples
from app.kg.queries import description_from_db, names_of_type
from app.kg.schema import GraphSchema
from app.kg.schema import with_article as an
from app.kg.semantics import ComponentSpec, ObjectSpec, TaskSpec
from app.kge.predict import FoldedIn, Ranked
from app.models.serving import Loaded

PARAMETERS = views.PARAMETER_RELATIONS


class UnknownTaskInstance(IrmkgError):
    code = "unknown_task_instance"

    @classmethod
    def named(cls, db: Database, name: str) -> UnknownTaskInstance:
        """The error for `name`, with the task instance of the graph it misspells or miscases, if one."""
        hint = did_you_mean(name, names_of_type(db, "Task_Instance"))
        return cls(f"unknown task instance {shown(name)}" + (f" ({hint})" if hint else ""))


class InvalidDescription(IrmkgError):
    code = "invalid_description"


class DescriptionConflict(IrmkgError):
    """A description of an object the graph knows that contradicts what the graph holds about it."""

    code = "description_conflicts_with_graph"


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
    warnings: list[str]


def check_description(schema: GraphSchema, spec: TaskSpec) -> None:
    problems = []
    for field, type_name, value in [("task", "Task_Category", spec.task)] + [
        (f"object.components[{i}].category", "Component_Category", c.category) for i, c in enumerate(spec.object.components)
    ] + [(f"object.components[{i}].material", "Material_Class", c.material) for i, c in enumerate(spec.object.components)]:
        msg = schema.check_member(type_name, value)
        if msg:
            problems.append(f"{field}: {msg.replace(repr(value), shown(value), 1)}")
    if not spec.object.components:
        problems.append("object.components: at least one component is needed")
    if problems:
        raise InvalidDescription("the task description does not fit the schema", details=problems)


Triple = tuple[str, str, str]
EXPECTED_TYPES = (("object.class", "Object_Class"), ("object.name", "Object_Instance"))


@dataclass(frozen=True)
class GraphFacts:
    """What the graph holds about the names a description uses: their entity types and, for a known object
    instance, its class and its components' categories and materials."""

    types: dict[str, str]
    triples: list[Triple]

    @classmethod
    def about(cls, spec: TaskSpec, types_of: Callable[[set[str]], dict[str, str]],
              heads_into: Callable[[set[str], tuple[str, ...]], Iterable[Triple]]) -> GraphFacts:
        """`types_of(names)` gives the known names' types; `heads_into(tails, relations)` the triples of those
        relations that end in those tails (from the database, or from a model version's triples)."""
        obj = spec.object
        named = {c.component_class for c in obj.components if c.component_class}
        types = types_of({obj.object_class, *([obj.name] if obj.name else []), *named})
        triples = list(heads_into({obj.name}, ("Instantiate_Object", "Is_Component_Of"))) \
            if obj.name and types.get(obj.name) == "Object_Instance" else []
        parts = {h for h, r, _ in triples if r == "Is_Component_Of"} | {n for n in named if types.get(n) == "Component_Class"}
        if parts:
            triples += heads_into(parts, ("Specify_Component", "Make"))
        return cls(types, triples)

    @classmethod
    def from_model(cls, loaded: Loaded, spec: TaskSpec) -> GraphFacts:
        """What the model version was trained on (no database read: fold-in answers on the event loop)."""
        graph, inc = loaded.state.graph, loaded.predictor.index.inc
        ids, rid = graph.entity_id, graph.relation_id
        return cls.about(
            spec, lambda names: {n: graph.entity_types[ids[n]] for n in names if n in ids},
            lambda tails, rels: [(graph.entities[h], r, t) for t in tails for r in rels
                                 for h in inc.get((ids[t], rid[r]), [])])

    @classmethod
    def from_db(cls, db: Database, spec: TaskSpec) -> GraphFacts:
        """What the graph in the database holds (it may know more than the active model), read through the
        repository's lookups in one read transaction."""
        with db.read() as session:
            def types_of(names: set[str]) -> dict[str, str]:
                return repo.entity_types_of(session, names)

            def heads_into(tails: set[str], relations: tuple[str, ...]) -> list[Triple]:
                return [(h, r, t) for r in relations
                        for t, heads in repo.neighbours(session, r, tails, inverse=True).items() for h in heads]

            return cls.about(spec, types_of, heads_into)

    def part(self, component_class: str) -> tuple[str | None, str | None]:
        """(category, material) the graph gives a component class."""
        cat = next((h for h, r, t in self.triples if r == "Specify_Component" and t == component_class), None)
        mat = next((h for h, r, t in self.triples if r == "Make" and t == component_class), None)
        return cat, mat

    def known_object(self, name: str | None) -> ObjectSpec | None:
        """The graph's own description of a known object instance."""
        if name is None or self.types.get(name) != "Object_Instance":
            return None
        cls_ = next((h for h, r, t in self.triples if r == "Instantiate_Object" and t == name), "")
        comps = tuple(ComponentSpec(*self.part(h), h) for h, r, t in self.triples if r == "Is_Component_Of" and t == name)
        return ObjectSpec(cls_, comps, name)


def check_against_graph(spec: TaskSpec, facts: GraphFacts) -> TaskSpec:
    """The task to answer for a checked description: the graph's own object when the description names a
    known object instance and agrees with it (every stated component is one of the object's), else `spec`.
    Names of another entity type are refused (422), a description that contradicts the graph too (409)."""
    obj = spec.object
    expected = [(field, name, type_name) for (field, type_name), name in zip(EXPECTED_TYPES, (obj.object_class, obj.name))]
    expected += [(f"object.components[{i}].component_class", c.component_class, "Component_Class")
                 for i, c in enumerate(obj.components)]
    wrong = [f"{field}: {shown(name)} is {an(found)} in the graph, not {an(type_name)}"
             for field, name, type_name in expected
             if name is not None and (found := facts.types.get(name)) not in (None, type_name)]
    if wrong:
        raise InvalidDescription("the description names entities of the wrong type", details=wrong)
    conflicts = []
    for i, c in enumerate(obj.components):
        if c.component_class and facts.types.get(c.component_class):
            category, material = facts.part(c.component_class)
            if category and c.category != category:
                conflicts.append(f"object.components[{i}].category: {shown(c.category)}, but the graph's "
                                 f"{c.component_class} is a {category}")
            if material and c.material != material:
                conflicts.append(f"object.components[{i}].material: {shown(c.material)}, but the graph's "
                                 f"{c.component_class} is made of {material}")
    known = facts.known_object(obj.name)
    if known is not None:
        if obj.object_class != known.object_class:
            conflicts.append(f"object.class: {shown(obj.object_class)}, but the graph's {known.name} is "
                             f"{an(known.object_class)}")
        left, matched = list(known.components), {}
        listing = ", ".join(f"{k.component_class} ({k.category}, {k.material})" for k in known.components)
        # Components named by class are matched first, so a class-less one cannot take a named one's place.
        for i, c in sorted(enumerate(obj.components), key=lambda ic: ic[1].component_class is None):
            same = (lambda k: k.component_class == c.component_class) if c.component_class else \
                (lambda k: (k.category, k.material) == (c.category, c.material))
            match = next((k for k in left if same(k)), None)
            if match is None:
                stated = f"{shown(c.component_class)} " if c.component_class else ""
                conflicts.append(f"object.components[{i}]: {stated}({shown(c.category)}, {shown(c.material)}) is none of "
                                 f"the graph's {known.name}'s components: {listing}")
            else:
                left.remove(match)
                matched[i] = match
    if conflicts:
        raise DescriptionConflict(f"the description contradicts the graph{f' about {known.name}' if known else ''}",
                                  details=conflicts)
    if known is None:
        return spec
    # The described components in their order (each now with its class), then those the description left out.
    comps = tuple(matched[i] for i in range(len(obj.components))) + tuple(sorted(left, key=lambda k: k.component_class or ""))
    return TaskSpec(spec.task, ObjectSpec(known.object_class, comps, known.name), spec.task_instance)


def extrapolations(new: list[Triple], new_types: dict[str, str]) -> list[str]:
    """What a folded-in answer rests on beyond the graph: an object class the graph does not know, or else a
    task class no object of the class had (a Screw on a plier)."""
    classes = [h for h, r, _ in new if r == "Instantiate_Object" and new_types.get(h) == "Object_Class"]
    if classes:
        return [f"the graph knows no object of class {c}: the answer rests on the components' categories and "
                "materials and on other classes" for c in classes]
    return [f"the graph has no {t}: no object of this class has a {h} task in it, so the answer carries over "
            f"other classes' {h} tasks — check that the task makes sense for the object"
            for h, r, t in new if r == "Specify_Task" and new_types.get(t) == "Task_Class"]


class PredictionService:
    def __init__(self, db: Database, schema: GraphSchema) -> None:
        self.db, self.schema = db, schema

    def for_task_instance(self, loaded: Loaded, name: str) -> Prediction:
        graph = loaded.state.graph
        if name in graph.entity_id and graph.entity_types[graph.entity_id[name]] == "Task_Instance":
            return self._answer(loaded, name, None, [])
        described = description_from_db(self.db, name)  # the graph may know it though the model predates it
        if not described:
            raise UnknownTaskInstance.named(self.db, name)
        new = [x for x in described if x[0] not in graph.entity_id or x[2] not in graph.entity_id]
        return self._answer(loaded, name, loaded.predictor.fold_in(new), new)

    def for_description(self, loaded: Loaded, spec: TaskSpec) -> Prediction:
        check_description(self.schema, spec)
        spec = check_against_graph(spec, GraphFacts.from_model(loaded, spec))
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
            warnings=extrapolations(new, new_types),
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


def predicted_gripper(loaded: Loaded, task_instance: str) -> str | None:
    """The gripper the model ranks first for a task instance it knows: the one a force level's setpoint is for."""
    ranked = loaded.predictor.predict(task_instance, ["Which_Gripper"])["Which_Gripper"]
    return ranked.names[0] if ranked.names else None


class UnknownEntity(IrmkgError):
    code = "unknown_entity"


def rank_links(loaded: Loaded, schema: GraphSchema, relation: str, *, head: str | None, tail: str | None,
               k: int) -> list[tuple[str, float, float]]:
    """(entity, score, probability) best first: tails of (head, relation, ?) among the relation's range
    type (narrowed like parameter candidates), or heads of (?, relation, tail) among its domain type."""
    rel = schema.relation(relation, shown(relation))
    graph, model = loaded.state.graph, loaded.state.model
    anchor = head if head is not None else tail
    if anchor not in graph.entity_id:
        hint = did_you_mean(anchor, graph.entity_id)
        raise UnknownEntity(f"the model does not know {shown(anchor)}" + (f" ({hint})" if hint else ""))
    aid, rid = graph.entity_id[anchor], graph.relation_id[relation]
    side, wanted = ("head", rel.domain) if head is not None else ("tail", rel.range)
    if (found := graph.entity_types[aid]) != wanted:
        raise SchemaViolation(f"{relation} links {an(rel.domain)} to {an(rel.range)}",
                              details=[f"{side}: {shown(anchor)} is {an(found)}, not {an(wanted)}"])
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
