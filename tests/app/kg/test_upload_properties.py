"""Property tests (hypothesis) for upload parsing and validation: any text is either parsed into well-formed
triples or refused with line-numbered problems; TSV and CSV round-trip; validation never crashes and either
accepts a batch with one type per new entity or names every offending triple."""

from __future__ import annotations

import csv
import io

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.errors import InputFileError, SchemaViolation
from app.kg.service import validate_triples
from app.kg.triples_io import NAME_RE, SourcedTriple, parse_triples

NAME = st.from_regex(r"\A[A-Za-z0-9][A-Za-z0-9_.\-]{0,30}\Z")
TRIPLE = st.tuples(NAME, NAME, NAME)
FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.text(max_size=400))
def test_any_text_parses_to_valid_names_or_is_refused_with_line_numbers(text):
    try:
        triples = parse_triples(text, source="upload")
    except InputFileError as exc:
        assert exc.details and all(d.startswith("line ") for d in exc.details)
        return
    for t in triples:
        assert all(NAME_RE.match(n) for n in (t.head, t.relation, t.tail))
        assert t.line is not None and t.line >= 1


@FAST
@given(st.lists(TRIPLE, max_size=30), st.sampled_from(["\t", ","]), st.booleans())
def test_tsv_and_csv_round_trip(rows, delimiter, header):
    buf = io.StringIO()
    writer = csv.writer(buf, delimiter=delimiter, lineterminator="\n")
    if header:
        writer.writerow(["head", "relation", "tail"])
    writer.writerows(rows)
    parsed = parse_triples(buf.getvalue(), source="upload", delimiter=delimiter)
    assert [(t.head, t.relation, t.tail) for t in parsed] == rows


def relation_triples(schema):
    rels = sorted(schema.relations)
    return st.lists(st.tuples(NAME, st.sampled_from(rels + ["Not_A_Relation"]), NAME), min_size=1, max_size=12)


@FAST
@given(data=st.data())
def test_validation_accepts_with_one_type_per_entity_or_names_every_offending_triple(schema, data):
    rows = data.draw(relation_triples(schema))
    batch = [SourcedTriple(h, r, t, line=i + 1) for i, (h, r, t) in enumerate(rows)]
    try:
        result = validate_triples(schema, batch)
    except SchemaViolation as exc:
        assert exc.details
        assert all(d.startswith("line ") for d in exc.details)
        return
    types: dict[str, str] = {}
    for t in batch:
        rel = schema.relations[t.relation]
        for name, need in ((t.head, rel.domain), (t.tail, rel.range)):
            assert types.setdefault(name, need) == need
    assert set(result.new_entities) == set(types)
