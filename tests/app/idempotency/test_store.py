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
