"""Loading the seed graph: idempotent, all-or-nothing, and the size of the paper's IRMKG."""

from __future__ import annotations

import pytest

from app.errors import InputFileError, SchemaViolation
from app.kg.paper import PAPER_ENTITIES, PAPER_TRIPLES
from app.kg.service import graph_stats, load_seed


def test_loading_the_seed_twice_is_harmless(db, schema, settings):
    first = load_seed(db, schema, settings.seed_path)
    assert first.added == first.total > 4000
    second = load_seed(db, schema, settings.seed_path)
    assert second.added == 0 and second.session_id == first.session_id
    assert sum(graph_stats(db)["triples"].values()) == first.total


def test_the_seed_is_within_ten_percent_of_the_papers_tables(db, schema, settings):
    load_seed(db, schema, settings.seed_path)
    stats = graph_stats(db)
    for table, paper in (("entities", PAPER_ENTITIES), ("triples", PAPER_TRIPLES)):
        for name, count in paper.items():
            assert abs(stats[table][name] - count) <= 0.10 * count, (name, stats[table][name], count)


@pytest.mark.parametrize(
    ("bad_line", "error", "expected"),
    [
        ("Saw\tInstantiate_Object\n", InputFileError, "expected 3 fields"),
        ("Steel\tMake\tSaw_Blade\n", SchemaViolation, "'Steel' is not a Material_Class"),
        # The seed is held to the same contradiction checks as an upload.
        ("Wrench\tInstantiate_Object\tPlier_1\n", SchemaViolation,
         "a second Instantiate_Object for Plier_1 (also {bad}:5: (Plier, Instantiate_Object, Plier_1))"),
        ("Lift_Plier_77\tWhich_Gripper\tSoft_Gripper\n", SchemaViolation, "Lift_Plier_77 has no Include triple"),
    ],
)
def test_a_bad_line_anywhere_in_the_seed_writes_nothing(db, schema, settings, tmp_path, bad_line, error, expected):
    lines = settings.seed_path.read_text().splitlines(keepends=True)
    at = len(lines) // 2
    lines.insert(at, bad_line)
    bad = tmp_path / "seed.tsv"
    bad.write_text("".join(lines))
    with pytest.raises(error) as info:
        load_seed(db, schema, bad)
    assert f"{bad}:{at + 1}: " in str(info.value) and expected.format(bad=bad) in str(info.value)
    assert graph_stats(db) == {"entities": {}, "triples": {}}


def test_a_seed_file_saved_with_a_byte_order_mark_loads(db, schema, settings, tmp_path):
    bom = tmp_path / "seed.tsv"
    bom.write_bytes(b"\xef\xbb\xbf" + settings.seed_path.read_bytes().split(b"\n", 1)[1])  # from the header on
    result = load_seed(db, schema, bom)
    assert result.added == result.total > 4000


def test_a_seed_file_that_is_not_utf8_is_refused_naming_the_line_or_the_utf16_it_is(db, schema, settings, tmp_path):
    text = settings.seed_path.read_text()
    latin = tmp_path / "latin1.tsv"
    lines = text.splitlines(keepends=True)
    latin.write_bytes("".join(lines[:9]).encode() + "Saw\tInstantiate_Object\tSäge_1\n".encode("latin-1"))
    with pytest.raises(InputFileError) as info:
        load_seed(db, schema, latin)
    assert str(info.value).startswith(f"{latin}:10: not valid UTF-8 (byte ")
    wide = tmp_path / "unicode-text.tsv"
    wide.write_bytes(text.encode("utf-16"))  # what a spreadsheet's "Unicode text" export writes
    with pytest.raises(InputFileError) as info:
        load_seed(db, schema, wide)
    assert str(info.value) == (f"{wide}: UTF-16 text (it begins with a UTF-16 byte-order mark, as a spreadsheet's "
                               '"Unicode text" export does); save it as UTF-8')
    assert graph_stats(db) == {"entities": {}, "triples": {}}
