"""Idempotency keys on a real SQLite file: reserve, complete, replay; refusals; expiry and the take-over
of a reservation whose request died. Time is passed in (`now=`)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from app.auth import keys
from app.idempotency import service
from app.idempotency.service import InProgress, KeyReused, Reservation, Stored

T0 = datetime(2026, 12, 13, 8, 0, tzinfo=UTC)
DAY = 24 * 3600.0


def at(seconds: float) -> datetime:
    return T0 + timedelta(seconds=seconds)


@pytest.fixture
def caller(db):
    row, _ = keys.create_key(db, b"s" * 32, "client", "idempotency test")
    return row.id


def digest(caller: int, body: bytes = b'{"a": 1}') -> str:
    return service.request_digest("POST", "/v1/jobs", "", body, caller)


def reserve(db, caller, key="k1", body=b'{"a": 1}', when=0.0):
    return service.reserve(db, caller, key, digest(caller, body), ttl_s=DAY, stale_s=300, now=at(when))


def test_the_digest_covers_method_path_query_body_and_api_key():
    base = service.request_digest("POST", "/v1/jobs", "", b"{}", 1)
    assert len({base, service.request_digest("PUT", "/v1/jobs", "", b"{}", 1),
                service.request_digest("POST", "/v1/jobs:batch", "", b"{}", 1),
                service.request_digest("POST", "/v1/jobs", "replace=true", b"{}", 1),
                service.request_digest("POST", "/v1/jobs", "", b"{ }", 1),
                service.request_digest("POST", "/v1/jobs", "", b"{}", 2)}) == 6


def test_a_completed_key_replays_and_a_running_one_refuses_duplicates(db, caller):
    first = reserve(db, caller)
    assert isinstance(first, Reservation)
    with pytest.raises(InProgress):
        reserve(db, caller, when=1)
    service.complete(db, first, 201, [["location", "/v1/jobs/7"]], b'{"id": 7}')
    assert reserve(db, caller, when=2) == Stored(201, [["location", "/v1/jobs/7"]], b'{"id": 7}')
    with pytest.raises(KeyReused):
        reserve(db, caller, body=b'{"a": 2}', when=3)


def test_a_released_key_can_be_used_again(db, caller):
    service.release(db, reserve(db, caller))
    assert isinstance(reserve(db, caller, when=1), Reservation)


def test_keys_expire_after_the_ttl(db, caller):
    service.complete(db, reserve(db, caller), 201, [], b"{}")
    assert isinstance(reserve(db, caller, when=DAY - 1), Stored)
    assert isinstance(reserve(db, caller, body=b'{"other": true}', when=DAY + 1), Reservation)  # forgotten


def test_a_reservation_whose_request_died_is_taken_over_after_the_stale_time(db, caller):
    dead = reserve(db, caller)
    with pytest.raises(InProgress):
        reserve(db, caller, when=299)
    taken = reserve(db, caller, when=301)
    assert isinstance(taken, Reservation) and taken != dead
    service.complete(db, dead, 201, [], b'{"late": true}')  # the first request's late completion changes nothing
    service.complete(db, taken, 201, [], b'{"id": 8}')
    assert reserve(db, caller, when=302).body == b'{"id": 8}'


def test_a_json_body_is_compared_in_canonical_form_and_any_other_body_as_it_came():
    one = service.canonical_body("application/json", b'{"b": [1, 2], "a": {"y": 1, "x": "\xc3\xa9"}}')
    two = service.canonical_body("application/json; charset=utf-8", b'{\n  "a": {"x": "\\u00e9", "y": 1},\n  "b": [1,2]}')
    assert one == two == '{"a":{"x":"é","y":1},"b":[1,2]}'.encode()
    assert service.canonical_body("application/problem+json", b'{"a": 1}') == b'{"a":1}'
    assert service.canonical_body("application/json", b'{"b": [2, 1]}') != service.canonical_body("application/json", b'{"b": [1, 2]}')
    tsv = b"Plier\tInstantiate_Object\tPlier_88\n"
    assert service.canonical_body("text/tab-separated-values", tsv) == tsv
    assert service.canonical_body(None, b'{"a":  1}') == b'{"a":  1}'  # not declared JSON: the bytes
    assert service.canonical_body("application/json", b'{"a": ') == b'{"a": '  # not JSON after all
    deep = b"[" * 100_000 + b"]" * 100_000
    assert service.canonical_body("application/json", deep) == deep  # too deep to parse: the bytes, no error


def test_answers_that_mean_retry_are_not_kept():
    assert [s for s in (200, 201, 202, 400, 404, 408, 409, 413, 422, 425, 429, 500, 503) if service.stored_status(s)] == [
        200, 201, 202, 400, 404, 409, 413, 422]
