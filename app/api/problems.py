"""Errors as RFC 9457 problem details (`application/problem+json`) with a stable `code`.

Domain code raises `IrmkgError` subclasses; one handler maps each code to a status, so routes never build
error responses by hand."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import TypeVar

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ValidationError
from sqlalchemy.exc import DataError, OperationalError, StatementError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.errors import IrmkgError, did_you_mean, shown

log = logging.getLogger("irmkg.api")
PROBLEM = "application/problem+json"
M = TypeVar("M", bound=BaseModel)

STATUS = {
    "invalid_file": 422, "schema_violation": 422, "invalid_description": 422, "invalid_request": 422,
    "conflicts_with_graph": 409, "description_conflicts_with_graph": 409, "unknown_task_instance": 404, "unknown_entity": 404, "session_not_found": 404,
    "model_not_found": 404, "key_not_found": 404, "model_not_activatable": 409, "no_active_model": 503,
    "unauthorized": 401, "forbidden": 403, "payload_too_large": 413, "training_diverged": 422,
    "invalid_parameters": 422, "job_not_found": 404, "stale_lease": 409,
    "webhook_not_found": 404, "invalid_webhook": 422, "idempotency_key_reused": 422, "idempotency_in_progress": 409,
    "invalid_outcome": 422, "outcome_conflict": 409, "job_not_cancellable": 409, "job_not_held": 409,
}
RETRY_AFTER_S = {"no_active_model": 30}  # a 503 says when to try again (the first model trains for about 30 s)


class Problem(BaseModel):
    """The error body of every 4xx/5xx answer."""

    model_config = {"json_schema_extra": {"examples": [{
        "type": "about:blank", "title": "schema violation", "status": 422, "code": "schema_violation",
        "detail": "1 triple(s) violate the IRMKG schema",
        "errors": ["line 3: (Steel, Make, Saw_Handle): 'Steel' is not a Material_Class (allowed: Ceramic, …)"],
        "request_id": "4f1c…"}]}}

    type: str = "about:blank"
    title: str
    status: int
    code: str
    detail: str
    errors: list[str] = []
    request_id: str | None = None


# What each status means, for the OpenAPI document (`documented`): the codes an integrator can branch on.
MEANINGS = {
    400: "`malformed_body`: the body is not valid JSON (or is nested too deeply to parse).",
    401: "`unauthorized`: no API key, or not a valid one.",
    403: "`forbidden`: the key's role may not do this.",
    404: "An unknown name: `unknown_task_instance`, `unknown_entity`, `job_not_found`, `session_not_found`, …",
    409: "Conflicts with the graph or the service state: `description_conflicts_with_graph`, `conflicts_with_graph`, "
         "`stale_lease`, `model_not_activatable`, …",
    413: "`payload_too_large`: the body or the batch is over its limit.",
    415: "`unsupported_media_type`: a body of a media type the route does not take.",
    422: "Input that does not fit the API's schema or the graph's: `invalid_request`, `invalid_description`, "
         "`schema_violation`, `invalid_parameters`, `out_of_range`, `invalid_text` (a NUL character), …",
    429: "`rate_limited`: the key is over its request rate; retry after `Retry-After` seconds.",
    503: "`no_active_model`: no model version is active yet (the first one is still training); "
         "`database_unavailable`: the database is locked, restarting or unreachable; `storage_full`: its disk is "
         "full. Retry after `Retry-After` seconds (with the same `Idempotency-Key`).",
}
RETRY_AFTER = {"Retry-After": {"description": "Seconds to wait before retrying.", "schema": {"type": "integer"}}}
HEADERS = {429: RETRY_AFTER, 503: RETRY_AFTER}


def documented(*statuses: int) -> dict[int, dict]:
    """OpenAPI `responses` entries for problem answers: the problem schema and what each status means."""
    return {s: {"model": Problem, "content": {PROBLEM: {}}, "description": MEANINGS[s],
                **({"headers": HEADERS[s]} if s in HEADERS else {})} for s in statuses}


class ApiError(IrmkgError):
    """An HTTP-level problem raised from the API layer (auth, limits, parameters)."""

    def __init__(self, status: int, code: str, message: str, *, details: list[str] | None = None, headers: dict | None = None) -> None:
        super().__init__(message, details=details)
        self.status, self.code, self.headers = status, code, headers or {}


def problem_response(request: Request, status: int, code: str, detail: str, errors: list[str] | None = None,
                     headers: dict | None = None) -> JSONResponse:
    body = Problem(title=code.replace("_", " "), status=status, code=code, detail=detail, errors=errors or [],
                   request_id=getattr(request.state, "request_id", None))
    return JSONResponse(body.model_dump(), status_code=status, media_type=PROBLEM, headers=headers)


def problem_of(exc: IrmkgError, request: Request | None = None) -> Problem:
    """The problem body an error answers with, e.g. for one failed item of a batch."""
    status = exc.status if isinstance(exc, ApiError) else STATUS.get(exc.code, 400)
    return Problem(title=exc.code.replace("_", " "), status=status, code=exc.code, detail=exc.message, errors=exc.details,
                   request_id=getattr(request.state, "request_id", None) if request else None)


def _field_errors(errors, prefix: tuple = ()) -> list[str]:
    # A validator's own message without pydantic's "Value error, " before it.
    return [f"{'.'.join(str(p) for p in (*prefix, *e['loc']))}: {e['msg'].removeprefix('Value error, ')}" for e in errors]


def invalid_request(request: Request | None, errors, prefix: tuple = ()) -> Problem:
    """The problem of input that does not match the API's schema (pydantic's errors, each naming its field)."""
    return Problem(title="invalid request", status=422, code="invalid_request",
                   detail="the request does not match the API's schema", errors=_field_errors(errors, prefix),
                   request_id=getattr(request.state, "request_id", None) if request else None)


def check_closed(parameter: str, value: str | None, allowed: Sequence[str], what: str) -> None:
    """A query filter over a closed vocabulary (task categories, failure reasons) takes one of its values: a
    miscased or misspelt one is 422 naming the one meant, rather than an empty page."""
    if value is None or value in allowed:
        return
    hint = did_you_mean(value, allowed) or "allowed: " + ", ".join(allowed)
    raise ApiError(422, "invalid_request", f"{shown(value)} is not {what} ({hint})",
                   details=[f"query.{parameter}: {shown(value)} is not {what}"])


def parse_item(model: type[M], raw: object, index: int, request: Request) -> M | Problem:
    """One item of a batch (`body.items.<index>`) as `model`, or the problem it would get on its own: a batch's
    items are validated one by one, so one bad item does not fail the others."""
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        return invalid_request(request, exc.errors(), ("body", "items", index))


def install(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api(request: Request, exc: ApiError):
        return problem_response(request, exc.status, exc.code, exc.message, exc.details, exc.headers)

    @app.exception_handler(IrmkgError)
    async def _domain(request: Request, exc: IrmkgError):
        retry = {"Retry-After": str(RETRY_AFTER_S[exc.code])} if exc.code in RETRY_AFTER_S else None
        return problem_response(request, STATUS.get(exc.code, 400), exc.code, exc.message, exc.details, retry)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        bad_json = next((e for e in errors if e["type"] == "json_invalid"), None)
        if bad_json is not None:  # FastAPI reports a body that does not parse as a validation error
            where = f" at character {bad_json['loc'][-1]}" if isinstance(bad_json["loc"][-1], int) else ""
            reason = (bad_json.get("ctx") or {}).get("error") or bad_json["msg"]
            return problem_response(request, 400, "malformed_body", f"the body is not valid JSON: {reason}{where}")
        return problem_response(request, 422, "invalid_request", "the request does not match the API's schema",
                                _field_errors(errors))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        code = {400: "malformed_body", 404: "not_found", 405: "method_not_allowed",
                413: "payload_too_large"}.get(exc.status_code, "http_error")
        detail = str(exc.detail)
        if exc.status_code == 400 and "parsing the body" in detail:
            detail = "the body is not valid JSON (or is nested too deeply to parse)"
        return problem_response(request, exc.status_code, code, detail, headers=exc.headers)  # e.g. 405's Allow

    @app.exception_handler(OverflowError)
    async def _overflow(request: Request, exc: OverflowError):
        return _out_of_range(request)

    @app.exception_handler(OperationalError)
    async def _operational(request: Request, exc: OperationalError):
        # Answered by the DatabaseUnusable middleware (app.api.middleware), which also sees the database errors
        # of the layers outside the routes: the idempotency layer's reads and writes.
        raise exc

    @app.exception_handler(StatementError)
    async def _statement(request: Request, exc: StatementError):
        # A number the database cannot hold (SQLite: 64-bit integers; PostgreSQL: "out of range").
        if isinstance(exc.orig, OverflowError) or isinstance(exc, DataError):
            return _out_of_range(request)
        log.exception("database error")
        return problem_response(request, 500, "internal_error", "the service failed to answer; the error is logged")

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.exception("unhandled error")
        return problem_response(request, 500, "internal_error", "the service failed to answer; the error is logged")


def _out_of_range(request: Request):
    return problem_response(request, 422, "out_of_range", "a number in the request is out of the range the service stores")

