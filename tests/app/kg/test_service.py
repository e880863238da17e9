"""Validation against the schema and all-or-nothing writes of triples."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from app.db.models import Entity, LearningSession, Triple
from app.errors import InputFileError, SchemaViolation
from app.kg import repository as repo
from app.kg.service import MemoryGraph, validate_triples, write_batch
from app.kg.triples_io import SourcedTriple, parse_triples

GOOD = [
    ("Saw", "Instantiate_Object", "Cross_Saw"),
    ("Saw_Handle", "Is_Component_Of", "Cross_Saw"),
    ("Handle", "Specify_Component", "Saw_Handle"),
    ("Wood", "Make", "Saw_Handle"),
    ("Grasp_Cross_Saw", "Include", "Cross_Saw"),
    ("Grasp_Cross_Saw", "Which_Gripper", "Parallel_Jaw_Gripper"),
]


def triples(rows):
    return [SourcedTriple(h, r, t, line=i + 1) for i, (h, r, t) in enumerate(rows)]


def test_entity_types_are_inferred_from_domain_and_range(schema):
    batch = validate_triples(schema, triples(GOOD))
    assert batch.new_entities["Saw"] == "Object_Class"
    assert batch.new_entities["Cross_Saw"] == "Object_Instance"
    assert batch.new_entities["Grasp_Cross_Saw"] == "Task_Instance"
    assert batch.new_entities["Parallel_Jaw_Gripper"] == "Gripper_Type"


@pytest.mark.parametrize(
    ("bad", "expected"),
    [
        (("Saw", "Which_Gripper", "Parallel_Jaw_Gripper"), "Saw is an Object_Class in the graph, Which_Gripper needs a Task_Instance"),
        (("Steel", "Make", "Saw_Handle"), "'Steel' is not a Material_Class"),
        (("Grasp_Cross_Saw", "Which_Gripper", "Vacuum_Hand"), "'Vacuum_Hand' is not a Gripper_Type"),
        (("Grasp_Cross_Saw", "Holds", "Cross_Saw"), "unknown relation 'Holds' (known: Instantiate_Object, "),
        (("Grasp_Cross_Saw", "which_gripper", "Soft_Gripper"), "unknown relation 'which_gripper' (did you mean Which_Gripper?)"),
        (("Grasp_Cross_Saw", "Which_Griper", "Soft_Gripper"), "unknown relation 'Which_Griper' (did you mean Which_Gripper?)"),
        (("Cross_Saw", "Include", "Saw_Handle"), "Which"),  # wrong types on both sides
    ],
)
def test_type_violations_are_refused_with_the_offending_triple(schema, bad, expected):
    with pytest.raises(SchemaViolation) as info:
        validate_triples(schema, triples([bad]), MemoryGraph(schema, GOOD))
    text = str(info.value)
    assert "line 1: (" + ", ".join(bad) + ")" in text
    if expected != "Which":
        assert expected in text


def test_a_type_conflict_inside_one_batch_names_both_lines(schema):
    rows = [("Saw", "Instantiate_Object", "Cross_Saw"), ("Cross_Saw", "Instantiate_Object", "Other")]
    with pytest.raises(SchemaViolation) as info:
        validate_triples(schema, triples(rows))
    assert "line 2" in str(info.value) and "line 1" in str(info.value)


def test_a_second_different_parameter_for_a_task_is_reported(schema):
    rows = GOOD + [("Grasp_Cross_Saw", "Which_Gripper", "Soft_Gripper")]
    with pytest.raises(SchemaViolation, match="a second Which_Gripper for Grasp_Cross_Saw"):
        validate_triples(schema, triples(rows))
    graph = MemoryGraph(schema, [("Grasp_Cross_Saw", "Which_Gripper", "Soft_Gripper")])
    batch = validate_triples(schema, triples(GOOD), graph)
    assert batch.conflicts and "the graph says Which_Gripper = Soft_Gripper" in batch.conflicts[0]


def test_writing_is_all_or_nothing(db, schema):
    batch = validate_triples(schema, triples(GOOD))
    with pytest.raises(RuntimeError):
        with db.write() as session:
            repo.sync_schema(session, schema)
            ls = LearningSession(kind="upload", status="queued")
            session.add(ls)
            session.flush()
            write_batch(session, batch, ls)
            raise RuntimeError("crash after the inserts, before the commit")
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(Triple)) == 0
        assert session.scalar(select(func.count()).select_from(Entity)) == 0


def test_parse_triples_lists_every_malformed_line():
    text = "head\trelation\ttail\nSaw\tInstantiate_Object\tCross_Saw\nonly\ttwo\nbad name\tMake\tX\n"
    with pytest.raises(InputFileError) as info:
        parse_triples(text, source="upload.tsv")
    assert info.value.details[0].startswith("line 3: expected 3 fields")
    assert info.value.details[1].startswith("line 4: 'bad name' is not a valid entity name")
    assert "upload.tsv" in str(info.value)


def test_a_line_of_one_field_that_other_separators_split_in_three_says_so():
    """A spreadsheet in a European locale saves "CSV" with semicolons; a TSV may arrive with commas."""
    with pytest.raises(InputFileError) as info:
        parse_triples("head;relation;tail\nSaw;Instantiate_Object;Cross_Saw\nSaw,Make\n", source="u.csv", delimiter=",")
    assert info.value.details == [
        "line 1: expected 3 fields (head, relation, tail), found 1: it has 3 separated by semicolons, where this CSV "
        "file takes commas",
        "line 2: expected 3 fields (head, relation, tail), found 1: it has 3 separated by semicolons, where this CSV "
        "file takes commas",
        "line 3: expected 3 fields (head, relation, tail), found 2"]
    with pytest.raises(InputFileError) as info:
        parse_triples("Saw,Instantiate_Object,Cross_Saw\nSaw\tMake\n", source="u.tsv")
    assert info.value.details == [
        "line 1: expected 3 fields (head, relation, tail), found 1: it has 3 separated by commas, where this TSV file "
        "takes tabs",
        "line 2: expected 3 fields (head, relation, tail), found 2"]
