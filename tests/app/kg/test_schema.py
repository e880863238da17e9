"""The schema file: the paper's Tables 1–2 as data, and clear errors for malformed files."""

from __future__ import annotations

import pytest

from app.errors import InputFileError
from app.kg.schema import load_schema


def test_default_schema_has_the_papers_types_relations_and_parameters(schema):
    assert len(schema.entity_types) == 10 and len(schema.relations) == 10
    assert schema.relations["Is_Component_Of"].domain == "Component_Class"
    assert schema.relations["Is_Component_Of"].range == "Object_Instance"
    assert schema.relations["Which_Force"].range == "Grasping_Force"
    assert [r.name for r in schema.parameter_relations] == ["Which_Gripper", "Which_Force", "Which_Component"]
    assert schema.entity_types["Material_Class"].members[:2] == ("Ceramic", "Fabric")
    assert schema.setpoints["Parallel_Jaw_Gripper"].levels == {"Weak": 15.0, "Medium": 25.0, "Strong": 35.0}
    assert schema.setpoints["Electric_Screwdriver"].unit == "Nm"
    steps = schema.relations["Which_Component"].candidates_via
    assert [(s.relation, s.inverse) for s in steps] == [("Include", False), ("Is_Component_Of", True)]
    assert schema.relations["Which_Component"].category_via == "Specify_Component"
    steps = schema.relations["Which_Gripper"].prior_via
    assert [(s.relation, s.inverse) for s in steps] == [("Include", False), ("Is_Component_Of", True), ("Make", True)]
    assert schema.relations["Which_Force"].prior_via == steps and not schema.relations["Which_Component"].prior_via
    # What makes a contradiction, as data: one class per object instance, one object per task instance, …
    assert sorted(r.name for r in schema.relations.values() if r.one_head_per_tail) == [
        "Instantiate_Object", "Instantiate_Task", "Make", "Specify_Component", "Specify_Task"]
    assert [r.name for r in schema.relations.values() if r.single_tail] == [
        "Include", "Which_Gripper", "Which_Force", "Which_Component"]
    assert all(r.requires == ("Include",) for r in schema.parameter_relations)
    steps = schema.entity_types["Task_Class"].one_via
    assert [str(s) for s in steps] == ["Instantiate_Task", "Include", "^Instantiate_Object"]


def test_a_different_graph_is_a_different_file(tmp_path):
    """A dexterous-hand graph with a which-finger relation loads without code changes."""
    path = tmp_path / "hand.toml"
    path.write_text(
        'name = "HandKG"\n'
        '[[entity_types]]\nname = "Grip_Task"\n'
        '[[entity_types]]\nname = "Finger"\nmembers = ["Thumb", "Index"]\n'
        '[[relations]]\nname = "Which_Finger"\ndomain = "Grip_Task"\nrange = "Finger"\nparameter = true\n'
    )
    hand = load_schema(path)
    assert [r.name for r in hand.parameter_relations] == ["Which_Finger"]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('name = "X"\n[[entity_types]\n', "line 2"),
        ('name = "X"\n[[entity_types]]\nname = "A"\n[[relations]]\nname = "R"\ndomain = "A"\nrange = "B"\n',
         "relations[0].range: unknown entity type 'B'"),
        ('name = "X"\ncolour = 1\n', "colour: unknown key"),
        ('name = "X"\n[[entity_types]]\nname = "A"\n[[relations]]\nname = "R"\ndomain = "A"\nrange = "A"\n'
         'category_via = "S"\n', "relations[R].category_via: unknown relation 'S'"),
        ('name = "X"\n[[entity_types]]\nname = "A"\n[[relations]]\nname = "R"\ndomain = "A"\nrange = "A"\n'
         'prior_via = ["R", "^Q"]\n', "relations[R].prior_via[1]: unknown relation 'Q'"),
        ('name = "X"\n[[entity_types]]\nname = "A"\n[[entity_types]]\nname = "B"\n[[relations]]\nname = "R"\n'
         'domain = "A"\nrange = "A"\ncategory_via = "S"\n[[relations]]\nname = "S"\ndomain = "A"\nrange = "B"\n',
         "S ends in B, not in R's range A"),
        ('name = "X"\n[[entity_types]]\nname = "A"\n[[entity_types]]\nname = "A"\n', "duplicate entity type 'A'"),
        ('name = "X"\n[[entity_types]]\nname = "A"\n[[relations]]\nname = "R"\ndomain = "A"\nrange = "A"\n'
         'one_head_per_tail = "yes"\n', "relations[0].one_head_per_tail: expected true or false"),
        ('name = "X"\n[[entity_types]]\nname = "A"\n[[relations]]\nname = "R"\ndomain = "A"\nrange = "A"\n'
         'requires = ["Q"]\n', "relations[R].requires[0]: unknown relation 'Q'"),
        ('name = "X"\n[[entity_types]]\nname = "A"\none_via = ["R", "R"]\n[[entity_types]]\nname = "B"\n'
         '[[relations]]\nname = "R"\ndomain = "A"\nrange = "B"\n',
         "entity_types[A].one_via[1]: R starts from A, but the path is at B here"),
    ],
)
def test_malformed_schema_files_name_the_file_and_the_problem(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputFileError) as info:
        load_schema(path)
    assert str(path) in str(info.value) and expected in str(info.value)
