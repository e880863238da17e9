"""The graph reads a job submission makes: a known task's description, as the graph holds it, found through
the triples' indexes rather than by reading every triple (the graph grows with every upload)."""

from __future__ import annotations

import pytest
from sqlalchemy import event, text

from app.kg.queries import description_from_db, entity_detail
from app.kg.service import load_seed
from app.kg.triples_io import parse_triples
from app.sessions.service import check_upload

# A new motor with a Lift, and a known task's force (already so in the graph): what a knowledge engineer uploads.
UPLOAD = """Stepper_Motor\tInstantiate_Object\tNEMA_34_Motor
NEMA_34_Body\tIs_Component_Of\tNEMA_34_Motor
Body\tSpecify_Component\tNEMA_34_Body
Metal\tMake\tNEMA_34_Body
Lift_Stepper_Motor\tInstantiate_Task\tLift_NEMA_34_Motor
Lift_NEMA_34_Motor\tInclude\tNEMA_34_Motor
Lift_NEMA_34_Motor\tWhich_Gripper\tHard_Suction_Cup
Lift_NEMA_34_Motor\tWhich_Force\tMedium
Lift_NEMA_34_Motor\tWhich_Component\tNEMA_34_Body
Lift_M4_Screw\tWhich_Force\tMedium
"""


def test_a_known_tasks_description_is_its_object_task_class_and_parts(db, schema, settings):
    load_seed(db, schema, settings.seed_path)
    got = set(description_from_db(db, "Screw_M4_Screw"))
    assert got == {
        ("Screw_M4_Screw", "Include", "M4_Screw"),
        ("Screw_Machine_Screw", "Instantiate_Task", "Screw_M4_Screw"),
        ("Screw", "Specify_Task", "Screw_Machine_Screw"),
        ("Machine_Screw", "Instantiate_Object", "M4_Screw"),
        ("Threaded_Shank", "Is_Component_Of", "M4_Screw"),
        ("Screw_Head", "Is_Component_Of", "M4_Screw"),
        ("Body", "Specify_Component", "Threaded_Shank"),
        ("Head", "Specify_Component", "Screw_Head"),
        ("Metal", "Make", "Threaded_Shank"),
        ("Metal", "Make", "Screw_Head"),
    }
    assert description_from_db(db, "Screw_M7_Screw") == []  # unknown: nothing, the caller answers 404
    assert description_from_db(db, "M4_Screw") == []  # an object, not a task instance


def _plans(db, run) -> list[str]:
    """The SQLite query plan of every statement `run` executes."""
    statements = []

    def keep(conn, cursor, statement, parameters, context, executemany):
        if statement.lstrip().upper().startswith("SELECT"):
            statements.append((statement, parameters))

    event.listen(db.engine, "before_cursor_execute", keep)
    try:
        run()
    finally:
        event.remove(db.engine, "before_cursor_execute", keep)
    with db.engine.connect() as conn:
        return [row[-1] for statement, parameters in statements
                for row in conn.exec_driver_sql("EXPLAIN QUERY PLAN " + statement, parameters).all()]


def test_a_tasks_description_an_entitys_triples_and_an_upload_check_read_no_whole_table_or_relation(db, schema, settings):
    if db.engine.dialect.name != "sqlite":
        pytest.skip("SQLite's query plans")
    load_seed(db, schema, settings.seed_path)
    with db.engine.connect() as conn:
        conn.execute(text("ANALYZE"))  # with statistics as without them: a planner with more to go on
    upload = parse_triples(UPLOAD, source="upload")
    assert check_upload(db, schema, upload).new_triples == 9  # it is checked as it is
    for run in (lambda: description_from_db(db, "Screw_M4_Screw"), lambda: entity_detail(db, "M4_Screw"),
                lambda: check_upload(db, schema, upload)):
        plans = _plans(db, run)
        assert plans, "no statement ran"
        triples = [p for p in plans if " triples " in f"{p} "]
        assert triples and all(p.startswith("SEARCH") for p in triples), plans
        # a search through the relation's index alone reads every triple of the relation
        assert not [p for p in triples if "ix_triples_relation_name" in p], plans
