"""Loading and checking the object world (`objects.yaml`): every error names the file, line and key."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from sim_worker.world.physics import CATEGORIES, MATERIALS, MATERIALS_ORDER

WORLD_PATH = Path(__file__).resolve().parent / "objects.yaml"
SHAPES = {"box": 3, "cylinder": 2, "sphere": 1}


class WorldFileError(ValueError):
    """A malformed object-world file; the message names file, line and key."""


@dataclass(frozen=True)
class Component:
    category: str
    component_class: str
    material: str
    shape: str
    size: tuple[float, ...]  # m: box (x, y, z), cylinder (diameter, length), sphere (diameter,)
    mass_kg: float
    axis: str = "z"
    lid: str | None = None  # "lift" | "hinge"
    hold_N: float | None = None
    thread_seat_Nm: float | None = None
    stiffness_N_per_m: float | None = None
    crush_N: float | None = None
    porous: bool | None = None
    rough: bool | None = None
    mount: str = "side"  # a Handle: beside the body (side) or across its top (top)

    @property
    def grip_width_m(self) -> float:
        """Width two horizontal fingers must span to hold it."""
        if self.shape == "box":
            return min(self.size[0], self.size[1])
        return self.size[0]

    @property
    def top_face(self) -> tuple[float, float]:
        """(smallest width of the face seen from above, curvature radius of that face; inf when flat)."""
        if self.shape == "box":
            return min(self.size[0], self.size[1]), math.inf
        if self.shape == "cylinder":
            d, length = self.size
            return (d, math.inf) if self.axis == "z" else (min(d, length), d / 2)
        return self.size[0], self.size[0] / 2

    @property
    def is_porous(self) -> bool:
        return MATERIALS[self.material].porous if self.porous is None else self.porous

    @property
    def is_rough(self) -> bool:
        return MATERIALS[self.material].rough if self.rough is None else self.rough

    @property
    def crush_limit_N(self) -> float:
        return self.crush_N if self.crush_N is not None else MATERIALS[self.material].crush_N


@dataclass(frozen=True)
class ObjectInstance:
    name: str
    object_class: str
    components: tuple[Component, ...]
    pourable: bool = False
    in_seed: bool = True

    @property
    def mass_kg(self) -> float:
        return sum(c.mass_kg for c in self.components)

    def first(self, category: str) -> Component | None:
        return next((c for c in self.components if c.category == category), None)

    @property
    def lid(self) -> Component | None:
        return self.first("Lid")

    @property
    def thread_head(self) -> Component | None:
        return next((c for c in self.components if c.thread_seat_Nm is not None), None)

    @property
    def deformable(self) -> Component | None:
        return next((c for c in self.components if c.stiffness_N_per_m is not None), None)


@dataclass(frozen=True)
class ObjectWorld:
    instances: dict[str, ObjectInstance]  # in file order
    source: str

    @property
    def classes(self) -> dict[str, list[ObjectInstance]]:
        out: dict[str, list[ObjectInstance]] = {}
        for inst in self.instances.values():
            out.setdefault(inst.object_class, []).append(inst)
        return out

    def seed_instances(self) -> list[ObjectInstance]:
        return [i for i in self.instances.values() if i.in_seed]


class _Marked(dict):
    """A mapping that remembers the line of each key."""

    lines: dict[str, int]
    line: int


class _Loader(yaml.SafeLoader):
    pass


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> _Marked:
    out = _Marked()
    out.lines, out.line = {}, node.start_mark.line + 1
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in out:
            raise WorldFileError(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
        out[key] = loader.construct_object(value_node, deep=True)
        out.lines[key] = key_node.start_mark.line + 1
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)

_COMPONENT_KEYS = {
    "category", "class", "material", "shape", "size", "mass", "axis", "lid", "hold_N", "thread_seat_Nm",
    "stiffness_N_per_m", "crush_N", "porous", "rough", "mount",
}
_INSTANCE_KEYS = {"components", "pourable", "in_seed"}


def _number(where: str, value: object, *, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise WorldFileError(f"{where}: expected a number, got {value!r}")
    if not low <= value <= high:
        raise WorldFileError(f"{where}: {value} is outside the plausible range {low}–{high}")
    return float(value)


def _component(where: str, raw: object) -> Component:
    if not isinstance(raw, _Marked):
        raise WorldFileError(f"{where}: expected a mapping of component keys")
    at = lambda key: f"{where} (line {raw.lines.get(key, raw.line)}) {key}"  # noqa: E731
    for key in raw:
        if key not in _COMPONENT_KEYS:
            raise WorldFileError(f"{at(key)}: unknown key (known: {', '.join(sorted(_COMPONENT_KEYS))})")
    for key in ("category", "class", "material", "shape", "size", "mass"):
        if key not in raw:
            raise WorldFileError(f"{where} (line {raw.line}): missing key {key!r}")
    category, material, shape = raw["category"], raw["material"], raw["shape"]
    if category not in CATEGORIES:
        raise WorldFileError(f"{at('category')}: unknown component category {category!r} (known: {', '.join(CATEGORIES)})")
    if material not in MATERIALS:
        raise WorldFileError(f"{at('material')}: unknown material {material!r} (known: {', '.join(MATERIALS_ORDER)})")
    if shape not in SHAPES:
        raise WorldFileError(f"{at('shape')}: unknown shape {shape!r} (known: {', '.join(SHAPES)})")
    cls = raw["class"]
    if not isinstance(cls, str) or not cls.replace("_", "").isalnum():
        raise WorldFileError(f"{at('class')}: {cls!r} is not a valid name")
    size = raw["size"]
    if not isinstance(size, list) or len(size) != SHAPES[shape]:
        raise WorldFileError(f"{at('size')}: a {shape} needs {SHAPES[shape]} dimension(s) in m, got {size!r}")
    dims = tuple(_number(at("size"), s, low=0.0002, high=3.0) for s in size)
    axis = raw.get("axis", "z")
    if axis not in ("x", "z") or (axis != "z" and shape != "cylinder"):
        raise WorldFileError(f"{at('axis')}: expected x or z, and only on a cylinder")
    lid = raw.get("lid")
    if lid is not None and (category != "Lid" or lid not in ("lift", "hinge")):
        raise WorldFileError(f"{at('lid')}: expected lift or hinge, on a Lid component")
    if category == "Lid" and lid is None:
        raise WorldFileError(f"{where} (line {raw.line}): a Lid needs `lid: lift|hinge`")
    mount = raw.get("mount", "side")
    if mount not in ("side", "top") or ("mount" in raw and category != "Handle"):
        raise WorldFileError(f"{at('mount')}: expected side or top, on a Handle component")
    opt = lambda key, low, high: None if key not in raw else _number(at(key), raw[key], low=low, high=high)  # noqa: E731
    for flag in ("porous", "rough"):
        if flag in raw and not isinstance(raw[flag], bool):
            raise WorldFileError(f"{at(flag)}: expected true or false")
    return Component(
        category=category, component_class=cls, material=material, shape=shape, size=dims,
        mass_kg=_number(at("mass"), raw["mass"], low=0.0005, high=25.0), axis=axis, lid=lid,
        hold_N=opt("hold_N", 0.0, 50.0), thread_seat_Nm=opt("thread_seat_Nm", 0.1, 20.0),
        stiffness_N_per_m=opt("stiffness_N_per_m", 10.0, 1e5), crush_N=opt("crush_N", 1.0, 500.0),
        porous=raw.get("porous"), rough=raw.get("rough"), mount=mount,
    )


def parse_world(text: str, source: str = "<memory>") -> ObjectWorld:
    try:
        raw = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except WorldFileError as exc:
        raise WorldFileError(f"{source}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark else ""
        raise WorldFileError(f"{source}: {line}{getattr(exc, 'problem', exc)}") from None
    if not isinstance(raw, _Marked) or "classes" not in raw or not isinstance(raw["classes"], _Marked):
        raise WorldFileError(f"{source}: expected a top-level `classes:` mapping")
    classes = raw["classes"]
    instances: dict[str, ObjectInstance] = {}
    component_classes: dict[str, tuple[str, str, str]] = {}
    for cname, insts in classes.items():
        cwhere = f"{source}:{classes.lines[cname]}: classes.{cname}"
        if not isinstance(cname, str) or not cname.replace("_", "").isalnum():
            raise WorldFileError(f"{cwhere}: {cname!r} is not a valid class name")
        if not isinstance(insts, _Marked) or not insts:
            raise WorldFileError(f"{cwhere}: expected a mapping of instances")
        for iname, body in insts.items():
            iwhere = f"{source}:{insts.lines[iname]}: classes.{cname}.{iname}"
            if not isinstance(iname, str) or not iname.replace("_", "").isalnum():
                raise WorldFileError(f"{iwhere}: {iname!r} is not a valid instance name")
            if iname in instances:
                raise WorldFileError(f"{iwhere}: instance {iname!r} is defined twice")
            if not isinstance(body, _Marked):
                raise WorldFileError(f"{iwhere}: expected a mapping with `components`")
            for key in body:
                if key not in _INSTANCE_KEYS:
                    raise WorldFileError(f"{iwhere}.{key}: unknown key (known: {', '.join(sorted(_INSTANCE_KEYS))})")
            comps_raw = body.get("components")
            if not isinstance(comps_raw, list) or not 1 <= len(comps_raw) <= 6:
                raise WorldFileError(f"{iwhere}.components: expected a list of 1–6 components")
            comps = tuple(_component(f"{iwhere}.components[{k}]", c) for k, c in enumerate(comps_raw))
            if sum(c.category == "Lid" for c in comps) > 1:
                raise WorldFileError(f"{iwhere}.components: at most one Lid")
            for k, comp in enumerate(comps):
                sig = (comp.category, comp.material, f"{iwhere}.components[{k}]")
                prior = component_classes.setdefault(comp.component_class, sig)
                if prior[:2] != sig[:2]:
                    raise WorldFileError(
                        f"{sig[2]}: component class {comp.component_class} is a {sig[1]} {sig[0]} here "
                        f"but a {prior[1]} {prior[0]} at {prior[2]}"
                    )
            for flag in ("pourable", "in_seed"):
                if flag in body and not isinstance(body[flag], bool):
                    raise WorldFileError(f"{iwhere}.{flag}: expected true or false")
            instances[iname] = ObjectInstance(
                iname, cname, comps, pourable=body.get("pourable", False), in_seed=body.get("in_seed", True)
            )
    clash = set(classes) & set(instances)
    if clash:
        raise WorldFileError(f"{source}: names used both as class and instance: {', '.join(sorted(clash))}")
    return ObjectWorld(instances, source)


def load_world(path: Path = WORLD_PATH) -> ObjectWorld:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise WorldFileError(f"{path}: object-world file not found") from None
    except UnicodeDecodeError:
        raise WorldFileError(f"{path}: not UTF-8 text") from None
    return parse_world(text, str(path))
