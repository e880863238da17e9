"""The graph schema as data: entity types, relations (domain → range) and parameter relations.

Loaded from a TOML file (default `app/kg/schemas/irmkg.toml`, the paper's Tables 1–2), so a different
manipulation graph needs a different file, not different code.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from app.errors import InputFileError, SchemaViolation, did_you_mean


@dataclass(frozen=True)
class PathStep:
    relation: str
    inverse: bool  # walk tail → head

    def __str__(self) -> str:
        return ("^" if self.inverse else "") + self.relation


@dataclass(frozen=True)
class EntityType:
    name: str
    description: str = ""
    members: tuple[str, ...] | None = None  # a closed vocabulary, or None for an open type
    # A path from an entity of this type along which it reaches one entity at most (a task class's instances
    # act on objects of one object class): uploads that would make it reach two are refused.
    one_via: tuple[PathStep, ...] = ()


@dataclass(frozen=True)
class Relation:
    name: str
    domain: str
    range: str
    parameter: bool = False
    description: str = ""
    candidates_via: tuple[PathStep, ...] = ()  # restricts a parameter relation's candidates
    # From a category to this relation's range (Specify_Component: Component_Category → Component_Class): a
    # candidate's score adds the log odds that tasks of the head's category take its category over the other
    # categories offered (app/kge/categories.py).
    category_via: str | None = None
    # From a task to what its gripper or force depends on (its object's materials): where nothing else in the
    # graph speaks for a new task, a candidate's score adds its share among the labelled tasks of the task's
    # category in that context (app/kge/categories.py).
    prior_via: tuple[PathStep, ...] = ()
    # Cardinality: each tail has one head (an object instance has one class), each head one tail (a task
    # instance includes one object). A parameter relation is one tail per head by definition; a contradiction of
    # the graph there is a conflict an upload may replace, elsewhere it is a schema violation.
    one_head_per_tail: bool = False
    one_tail_per_head: bool = False
    requires: tuple[str, ...] = ()  # relations the head must also have, in the graph or in the same upload

    @property
    def single_tail(self) -> bool:
        return self.one_tail_per_head or self.parameter


@dataclass(frozen=True)
class Setpoint:
    unit: str
    levels: dict[str, float]


@dataclass(frozen=True)
class GraphSchema:
    name: str
    version: int
    entity_types: dict[str, EntityType]
    relations: dict[str, Relation]
    setpoints: dict[str, Setpoint] = field(default_factory=dict)
    source: str = "<memory>"

    @property
    def parameter_relations(self) -> list[Relation]:
        return [r for r in self.relations.values() if r.parameter]

    def relation(self, name: str, quoted: str | None = None) -> Relation:
        try:
            return self.relations[name]
        except KeyError:
            raise SchemaViolation(self.unknown_relation(name, quoted)) from None

    def unknown_relation(self, name: str, quoted: str | None = None) -> str:
        """The message for a relation the schema lacks (`quoted`: the name as the message shows it): the one
        meant when it is misspelt or miscased, else the relations the schema has."""
        hint = did_you_mean(name, self.relations) or "known: " + ", ".join(self.relations)
        return f"unknown relation {quoted or repr(name)} ({hint})"

    def setpoint(self, gripper: str, level: str) -> tuple[float, str] | None:
        """The physical value and unit (N, MPa, Nm) of a force level on a gripper, if the schema gives one."""
        sp = self.setpoints.get(gripper)
        return (sp.levels[level], sp.unit) if sp and level in sp.levels else None

    def check_member(self, type_name: str, entity: str) -> str | None:
        """Return a message when `entity` is not allowed in the closed type `type_name`."""
        members = self.entity_types[type_name].members
        if members is not None and entity not in members:
            return f"{entity!r} is not {with_article(type_name)} (allowed: {', '.join(members)})"
        return None


def with_article(name: str) -> str:
    """`a Task_Instance`, `an Object_Class`: a type or relation name with its article, for messages."""
    return ("an " if name[:1].lower() in "aeiou" else "a ") + name


def _fail(path: Path, key: str, problem: str) -> InputFileError:
    return InputFileError(f"{path}: {key}: {problem}")


def _str(path: Path, key: str, value: object) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail(path, key, f"expected a non-empty string, got {value!r}")
    return value


def _bool(path: Path, key: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise _fail(path, key, "expected true or false")
    return value


def _steps(path: Path, key: str, value: object) -> tuple[PathStep, ...]:
    """A path as written in the file: relation names, `^` walking one backwards (tail → head)."""
    if not isinstance(value, list):
        raise _fail(path, key, "expected a list of relation names")
    return tuple(PathStep(s.lstrip("^"), s.startswith("^")) for s in (_str(path, f"{key}[{j}]", s) for j, s in enumerate(value)))


def _walk_types(path: Path, key: str, start: str, steps: tuple[PathStep, ...], relations: dict[str, Relation]) -> str:
    """The entity type a path from `start` ends in; fails on an unknown relation or a step that does not fit."""
    at = start
    for j, step in enumerate(steps):
        rel = relations.get(step.relation)
        if rel is None:
            raise _fail(path, f"{key}[{j}]", f"unknown relation {step.relation!r}")
        src, dst = (rel.range, rel.domain) if step.inverse else (rel.domain, rel.range)
        if src != at:
            raise _fail(path, f"{key}[{j}]", f"{step} starts from {src}, but the path is at {at} here")
        at = dst
    return at


def load_schema(path: Path) -> GraphSchema:
    """Read and check a schema file; errors name the file and the key (TOML syntax errors the line)."""
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFileError(f"{path}: schema file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{path}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None

    known = {"name", "version", "entity_types", "relations", "setpoints"}
    for key in raw:
        if key not in known:
            raise _fail(path, key, f"unknown key (expected one of {', '.join(sorted(known))})")
    name = _str(path, "name", raw.get("name"))
    version = raw.get("version", 1)
    if not isinstance(version, int):
        raise _fail(path, "version", "expected an integer")

    types: dict[str, EntityType] = {}
    for i, item in enumerate(raw.get("entity_types") or []):
        key = f"entity_types[{i}]"
        tname = _str(path, f"{key}.name", item.get("name"))
        if tname in types:
            raise _fail(path, f"{key}.name", f"duplicate entity type {tname!r}")
        members = item.get("members")
        if members is not None:
            if not isinstance(members, list) or not members:
                raise _fail(path, f"{key}.members", "expected a non-empty list of names")
            members = tuple(_str(path, f"{key}.members[{j}]", m) for j, m in enumerate(members))
            if len(set(members)) != len(members):
                raise _fail(path, f"{key}.members", "duplicate member")
        types[tname] = EntityType(tname, str(item.get("description", "")), members,
                                  _steps(path, f"{key}.one_via", item.get("one_via", [])))
    if not types:
        raise _fail(path, "entity_types", "at least one entity type is required")

    relations: dict[str, Relation] = {}
    for i, item in enumerate(raw.get("relations") or []):
        key = f"relations[{i}]"
        rname = _str(path, f"{key}.name", item.get("name"))
        if rname in relations:
            raise _fail(path, f"{key}.name", f"duplicate relation {rname!r}")
        domain = _str(path, f"{key}.domain", item.get("domain"))
        range_ = _str(path, f"{key}.range", item.get("range"))
        for side, tname in (("domain", domain), ("range", range_)):
            if tname not in types:
                raise _fail(path, f"{key}.{side}", f"unknown entity type {tname!r}")
        parameter = _bool(path, f"{key}.parameter", item.get("parameter", False))
        steps = {via: _steps(path, f"{key}.{via}", item.get(via, [])) for via in ("candidates_via", "prior_via")}
        category_via = item.get("category_via")
        if category_via is not None:
            category_via = _str(path, f"{key}.category_via", category_via)
        requires = item.get("requires", [])
        if not isinstance(requires, list):
            raise _fail(path, f"{key}.requires", "expected a list of relation names")
        relations[rname] = Relation(
            rname, domain, range_, parameter, str(item.get("description", "")), steps["candidates_via"], category_via,
            steps["prior_via"], _bool(path, f"{key}.one_head_per_tail", item.get("one_head_per_tail", False)),
            _bool(path, f"{key}.one_tail_per_head", item.get("one_tail_per_head", False)),
            tuple(_str(path, f"{key}.requires[{j}]", r) for j, r in enumerate(requires)))
    if not relations:
        raise _fail(path, "relations", "at least one relation is required")
    for rel in relations.values():
        for via, path_steps in (("candidates_via", rel.candidates_via), ("prior_via", rel.prior_via)):
            end = _walk_types(path, f"relations[{rel.name}].{via}", rel.domain, path_steps, relations)
            if via == "candidates_via" and path_steps and end != rel.range:
                raise _fail(path, f"relations[{rel.name}].candidates_via", f"ends in {end}, not in {rel.name}'s range {rel.range}")
        for j, need in enumerate(rel.requires):
            other = relations.get(need)
            if other is None:
                raise _fail(path, f"relations[{rel.name}].requires[{j}]", f"unknown relation {need!r}")
            if other.domain != rel.domain:
                raise _fail(path, f"relations[{rel.name}].requires[{j}]",
                            f"{need} starts from {other.domain}, not from {rel.name}'s domain {rel.domain}")
        if rel.category_via is not None:
            via = relations.get(rel.category_via)
            if via is None:
                raise _fail(path, f"relations[{rel.name}].category_via", f"unknown relation {rel.category_via!r}")
            if via.range != rel.range:
                raise _fail(path, f"relations[{rel.name}].category_via",
                            f"{via.name} ends in {via.range}, not in {rel.name}'s range {rel.range}")

    for t in types.values():
        _walk_types(path, f"entity_types[{t.name}].one_via", t.name, t.one_via, relations)

    members_anywhere = {m for t in types.values() for m in (t.members or ())}
    setpoints: dict[str, Setpoint] = {}
    for owner, table in (raw.get("setpoints") or {}).items():
        key = f"setpoints.{owner}"
        if owner not in members_anywhere:
            raise _fail(path, key, f"{owner!r} is not a member of any closed entity type")
        unit = _str(path, f"{key}.unit", table.get("unit"))
        levels: dict[str, float] = {}
        for level, value in table.items():
            if level == "unit":
                continue
            if level not in members_anywhere:
                raise _fail(path, f"{key}.{level}", f"{level!r} is not a member of any closed entity type")
            if not isinstance(value, (int, float)) or isinstance(value, bool) or value <= 0:
                raise _fail(path, f"{key}.{level}", f"expected a positive number, got {value!r}")
            levels[level] = float(value)
        setpoints[owner] = Setpoint(unit, levels)

    return GraphSchema(name, version, types, relations, setpoints, source=str(path))
