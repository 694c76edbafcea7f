"""One error path from every refusal to an HTTP answer.

Every error answer has the shape of :class:`burden.service.answers.ErrorAnswer`: a list of
``{field, reason, type}`` and the request id. The submitted value is never echoed: it may be a
NaN or an infinity, which JSON cannot carry (FastAPI's default 422 echoes it and then fails).

Domain errors (the model's :class:`~burden.model.errors.BurdenError` and the dump log's
:class:`LogConflict` and :class:`NotInLog`) carry no HTTP status: :data:`STATUS_OF` maps each
kind to one here, so routes and the state only raise them. Faults of the service itself (the
storage, a corrupt log, the what-if executor at capacity) are :class:`ServiceFault` errors, answered
503 with ``Retry-After`` where a retry can help. :class:`LogRefused` is what start-up raises
when the dump log cannot be served; ``burden serve`` prints it and exits with status 2.
"""

from __future__ import annotations

import email.message
import json
import re
from types import UnionType
from typing import Annotated, Any, Union, get_args, get_origin

import structlog
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException
from starlette.requests import ClientDisconnect
from starlette.routing import Match

from burden.model.errors import TOO_LARGE_FOR_A_FLOAT, BurdenError, UnknownName, shown

from .schemas import PATTERN_RULES

log = structlog.get_logger("burden.service")

MODEL_FIELDS = [
    (re.compile(r"^(reference_)?stock_lines?\b"), r"\g<0>_m"),
    (re.compile(r"^angles\b"), "angles_deg"),
    (re.compile(r"\.angle$"), ".angle_deg"),
    (re.compile(r"^effects\."), "scene.effects."),
]
"""How the model names the fields of a request (``stock_line``) and how the request names them."""
DUMP_FIELDS = [(re.compile(r"^matrix\.(ore|coke)"), "matrix"), (re.compile(r"^batches\[0\]\.mass$"), "batch_mass_kg")]
"""A dump's matrix is one material's gear list, and its one batch has the request's mass."""
TYPE_REASONS = {
    "float_type": "must be a JSON number such as 3.0",
    "int_type": "must be a JSON integer such as 3",
    "string_type": "must be a JSON string",
    "list_type": "must be a JSON array",
    "model_attributes_type": "must be a JSON object",
    "dict_type": "must be a JSON object",
}
"""Reasons that say what to send instead, for pydantic's type errors (a dump's types are strict)."""
GIVEN_INSTEAD = {bool: "true or false", str: "text", float: "a number with a decimal point", int: "a number",
                 list: "an array", dict: "an object", type(None): "null"}
"""What a type error's value was, by its JSON type, where a reason says what it must not be: the
what-ifs read text as a number, so only what was sent is named."""
ECHOED_TYPES = frozenset({"greater_than", "greater_than_equal", "less_than", "less_than_equal", "finite_number",
                          "literal_error", "int_parsing", "float_parsing", "int_from_float", "string_too_short",
                          "string_too_long", "datetime_parsing", "timezone_aware"})
"""pydantic's errors of one value whose message does not say that value: the reason adds it."""


class LogConflict(BurdenError):
    """A ``dump_id`` the log holds with another body; ``differing`` names the fields that differ."""

    def __init__(self, field: str, reason: str, differing: list[str]):
        self.differing = differing
        super().__init__(field, reason)


class NotInLog(BurdenError):
    """A dump the log does not hold."""


class RepeatedKeys(ValueError):
    """A JSON body with an object that gives a key more than once, at each of ``locs``
    (``("body", "matrix", 0, "gear")``): JSON keeps the last value silently, and which one the
    sender meant is ambiguous."""

    def __init__(self, locs: list[tuple]):
        super().__init__(f"repeated keys: {locs}")
        self.locs = locs


class NotUtf8(ValueError):
    """A JSON body whose first bytes are those of ``encoding``, UTF-16 or UTF-32, with or without a byte
    order mark (RFC 8259, section 8.1: JSON exchanged between systems is UTF-8)."""

    def __init__(self, encoding: str):
        super().__init__(f"a body in {encoding}")
        self.encoding = encoding


STATUS_OF = {LogConflict: (409, "conflict"), NotInLog: (404, "not_found")}
"""HTTP status and error type of the domain errors that are not a 422."""

MAX_ITEMS = 20
"""Error items listed in one answer; the rest are counted in a last item (a body with 60,000
unknown fields must not get a 10 MB answer)."""
MAX_FIELD_CHARS = 200
"""A field name longer than this is cut in an error item (a key can be as long as the body)."""


class ServiceFault(Exception):
    """A fault of the service, not of the request: answered 503.

    ``retry_after_s`` becomes the ``Retry-After`` header; ``None`` where a retry cannot help.
    ``since`` is when the fault began (UTC, ISO 8601), where it lasts.
    """

    kind = "service_fault"
    retry_after_s: int | None = None

    def __init__(self, field: str, reason: str, since: str | None = None):
        super().__init__(f"{field}: {reason}")
        self.field, self.reason, self.since = field, reason, since


class StorageFault(ServiceFault):
    """The dump log cannot be read or written (an I/O error, a full disk, a file that cannot be opened)."""

    kind, retry_after_s = "storage_fault", 5


class LogCorrupt(ServiceFault):
    """The dump log's file is damaged: retrying cannot help, restoring it from a backup can."""

    kind = "log_corrupt"


class LogBusy(ServiceFault):
    """Another program holds the database's write lock for longer than the busy timeout."""

    kind, retry_after_s = "log_busy", 1


class ConnectionsBusy(ServiceFault):
    """Every connection of the service's pool to the dump log stayed in use past the pool's timeout:
    as many requests at once as it has connections, each waiting (on a lock another program holds,
    say)."""

    kind, retry_after_s = "connections_busy", 1


class WhatIfsBusy(ServiceFault):
    """Every what-if worker is busy and the queue is full."""

    kind, retry_after_s = "what_ifs_busy", 1


class LogRefused(Exception):
    """The dump log cannot be served (held by another process, corrupt, foreign, unreachable)."""

    def __init__(self, what: str, why: str):
        super().__init__(f"{what}: {why}")
        self.what, self.why = what, why


class ApiError(Exception):
    """A refusal of the HTTP layer itself (401, or a 422 on a setting's limit)."""

    def __init__(self, status_code: int, field: str, reason: str, type_: str, **extra):
        super().__init__(f"{field}: {reason}")
        self.status_code, self.item = status_code, {"field": field, "reason": reason, "type": type_, **extra}


def request_id(request: Request) -> str | None:
    return getattr(request.state, "request_id", None)


def error_answer(request: Request, status_code: int, items: list[dict], kind: str,
                 headers: dict[str, str] | None = None) -> JSONResponse:
    """The error answer; counts rejected inputs and notes the refusal for the request's log line."""
    items = capped(items)
    if status_code in (409, 413, 422):
        route = getattr(request.scope.get("route"), "path", "unmatched")
        for item in items:
            request.app.state.metrics.rejected.labels(route, item["type"]).inc()
    request.state.refused = {"reason": kind, "fields": [item["field"] for item in items]}
    return JSONResponse({"detail": items, "request_id": request_id(request)}, status_code=status_code,
                        headers=headers)


def capped(items: list[dict]) -> list[dict]:
    """At most :data:`MAX_ITEMS` items, the last saying how many more there were; long field names cut."""
    listed = [{**item, "field": _cut(item["field"]),
               **({"loc": [_cut(p) if isinstance(p, str) else p for p in item["loc"]]} if "loc" in item else {})}
              for item in items[:MAX_ITEMS]]
    if len(items) > MAX_ITEMS:
        listed.append({"field": "body", "reason": f"{len(items) - MAX_ITEMS:,} more problems of the same "
                       "request are not listed", "type": "more_errors"})
    return listed


def _cut(field: str) -> str:
    return field if len(field) <= MAX_FIELD_CHARS else field[:MAX_FIELD_CHARS] + "..."


def field_path(loc) -> str:
    """``("body", "matrix", "ore", 0, "rings")`` as ``matrix.ore[0].rings``."""
    parts = list(loc[1:]) if loc and loc[0] in ("body", "query", "path", "header") else list(loc)
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or (loc[0] if loc else "body")


def request_field(model_field: str, path: str) -> str:
    """The request's name of a field the model names ``model_field``."""
    rules = MODEL_FIELDS + (DUMP_FIELDS if path.startswith("/v1/dumps") else [])
    for pattern, replacement in rules:
        model_field = pattern.sub(replacement, model_field)
    return model_field


def _strip(annotation):
    while True:
        origin = get_origin(annotation)
        if origin is Annotated:
            annotation = get_args(annotation)[0]
        elif origin in (Union, UnionType):
            annotation = next(a for a in get_args(annotation) if a is not type(None))
        else:
            return annotation


def valid_fields(request: Request, loc) -> list[str] | None:
    """The fields the body model allows where an unknown one was sent."""
    body = getattr(request.scope.get("route"), "body_field", None)
    node: Any = body.field_info.annotation if body is not None else None
    for part in loc[1:-1]:
        node = _strip(node)
        if isinstance(part, int):
            node = get_args(node)[0] if get_origin(node) is list else None
        elif isinstance(node, type) and issubclass(node, BaseModel) and part in node.model_fields:
            node = node.model_fields[part].annotation
        else:
            return None
    node = _strip(node)
    return sorted(node.model_fields) if isinstance(node, type) and issubclass(node, BaseModel) else None


def pydantic_reason(error: dict) -> str:
    """pydantic's message of an error, without the prefix it puts before the message of the exception
    behind it: "Value error, " before a validator's ``ValueError``, "Invalid JSON: " before the decoder's."""
    ctx = error.get("ctx") or {}
    return str(ctx["error"]) if error["type"] in ("value_error", "json_invalid") and "error" in ctx else error["msg"]


def type_reason(error: dict) -> str:
    """The reason of a pydantic error: for a type error, what to send instead (:data:`TYPE_REASONS`)
    and what was sent (:data:`GIVEN_INSTEAD`), except for an integer too large for a float, which is a
    JSON number, just out of range; for a pattern with a rule in words (:data:`PATTERN_RULES`), the
    rule and what was sent; else :func:`pydantic_reason`, and the value for :data:`ECHOED_TYPES`."""
    value = error.get("input")
    if error["type"] == "float_type" and isinstance(value, int) and not isinstance(value, bool):
        return f"is out of range: {TOO_LARGE_FOR_A_FLOAT}"
    if error["type"] == "string_pattern_mismatch" and error["ctx"]["pattern"] in PATTERN_RULES:
        return f"{PATTERN_RULES[error['ctx']['pattern']]}, got {_echo(value)}"
    reason = TYPE_REASONS.get(error["type"])
    if reason is None:
        reason = pydantic_reason(error)
        return f"{reason}, got {_echo(value)}" if error["type"] in ECHOED_TYPES else reason
    given = GIVEN_INSTEAD.get(type(value))
    return f"{reason}, not {given}" if given else reason


def _echo(value) -> str:
    """A refused value as its reason says it: JSON's words for null, true and false, else :func:`shown`."""
    return json.dumps(value) if value is None or isinstance(value, bool) else shown(value)


def _validation_item(request: Request, error: dict) -> dict:
    loc = list(error.get("loc", ()))
    reason = type_reason(error)
    if error["type"] == "json_invalid":
        reason = f"body is not valid JSON: {reason} at character {loc[-1] if len(loc) > 1 else 0}"
        loc = ["body"]
    item = {"field": field_path(loc), "reason": reason, "type": error["type"], "loc": loc}
    if error["type"] == "extra_forbidden":
        item["reason"] = "is not a known field"
        item["valid"] = valid_fields(request, loc)
    return item


def not_json_item(request: Request) -> dict:
    """The refusal of a body that was not sent as JSON (a plain ``curl -d`` sends it as a form)."""
    got = request.headers.get("content-type")
    got = _cut(got) if got else "no Content-Type"
    return {"field": "Content-Type", "reason": f"send the body as JSON with Content-Type: application/json "
            f"(got {got})", "type": "content_type", "loc": ["header", "content-type"]}


async def validation_failed(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = exc.errors()
    if isinstance(exc.body, bytes):
        # FastAPI parses a body as JSON only under a JSON Content-Type and else validates the raw
        # bytes, which fails as "not a dictionary": the Content-Type is what to fix, said once.
        errors = [e for e in errors if not e.get("loc") or e["loc"][0] != "body"]
        items = [not_json_item(request)] + [_validation_item(request, e) for e in errors]
    else:
        items = [_validation_item(request, e) for e in errors]
    return error_answer(request, 422, items, "invalid request")


def _status_of(exc: BurdenError) -> tuple[int, str]:
    return STATUS_OF.get(type(exc), (422, re.sub(r"(?<!^)(?=[A-Z])", "_", type(exc).__name__).lower()))


def _domain_item(request: Request, exc: BurdenError) -> dict:
    item = {"field": request_field(exc.field, request.url.path), "reason": exc.reason, "type": _status_of(exc)[1],
            "model_field": exc.field}
    if isinstance(exc, UnknownName):
        item["valid"] = list(exc.valid)
    if isinstance(exc, LogConflict):
        item["differing"] = exc.differing
    return item


async def domain_refused(request: Request, exc: BurdenError) -> JSONResponse:
    status, kind = _status_of(exc.errors[0])
    items = [_domain_item(request, error) for error in exc.errors]
    return error_answer(request, status, items, kind if status != 422 else "refused by the model")


async def api_refused(request: Request, exc: ApiError) -> JSONResponse:
    return error_answer(request, exc.status_code, [exc.item], exc.item["type"])


async def http_refused(request: Request, exc: HTTPException) -> JSONResponse:
    if exc.status_code == 400 and isinstance(exc.__cause__, ClientDisconnect):
        # No one reads this answer: its status is for the request's log line (nginx's 499).
        reason = ("the connection ended before the body did: the client closed it, or the service "
                  "cut it when the body paused for BURDEN_HEADER_TIMEOUT_S")
        return error_answer(request, 499, [{"field": "body", "reason": reason, "type": "client_disconnected"}],
                            "client_disconnected")
    if exc.status_code == 400 and isinstance(exc.__cause__, RepeatedKeys):
        items = [{"field": field_path(loc), "reason": "is given more than once in its object: JSON keeps one of "
                  "the values silently, and which one was meant is ambiguous; send the key once",
                  "type": "duplicate_key", "loc": list(loc)} for loc in exc.__cause__.locs]
        return error_answer(request, 422, items, "invalid request")
    if exc.status_code == 400:  # FastAPI's other 400: a body it could not decode (not UTF-8)
        cause = exc.__cause__
        reason = not_utf8_reason(request, cause) if isinstance(cause, UnicodeDecodeError | NotUtf8) \
            else cause or exc.detail
        return error_answer(request, 422, [{"field": "body", "reason": f"body is not valid JSON: {reason}",
                                            "type": "json_invalid"}], "json_invalid")
    headers = exc.headers
    if exc.status_code == 405:
        allowed = allowed_methods(request, (headers or {}).get("Allow", ""))
        headers = {**(headers or {}), "Allow": ", ".join(allowed)}
        reason = f"{request.method} is not served here: this path answers {', '.join(allowed)}"
    elif exc.status_code == 413:
        reason = f"the body exceeds {request.app.state.settings.max_body_bytes} bytes"
    else:
        reason = str(exc.detail)
    kinds = {404: "not_found", 405: "method_not_allowed", 413: "body_too_large"}
    kind = kinds.get(exc.status_code, "http_error")
    field = "body" if exc.status_code == 413 else "path"
    return error_answer(request, exc.status_code, [{"field": field, "reason": reason, "type": kind}], kind, headers)


def not_utf8_reason(request: Request, error: UnicodeDecodeError | NotUtf8) -> str:
    """Which byte could not be read, or which encoding the body is in, and the fix: JSON is UTF-8
    (RFC 8259), whatever charset the Content-Type names (``application/json; charset=latin-1`` is
    read as UTF-8 all the same)."""
    message = email.message.Message()
    message["content-type"] = request.headers.get("content-type", "")
    charset = message.get_content_charset()
    named = f" (its Content-Type names charset={_cut(charset)}, which is not read)" \
        if charset and charset.replace("-", "") != "utf8" else ""
    found = f"its first bytes are those of {error.encoding.upper()}, not UTF-8" if isinstance(error, NotUtf8) \
        else f"byte 0x{error.object[error.start]:02x} at position {error.start} cannot be read as {error.encoding}"
    return f"{found}: send the body as UTF-8{named}"


def allowed_methods(request: Request, named: str) -> list[str]:
    """The methods of every route on the request's path: those the router ``named`` (only the first
    route's: ``PUT /v1/dumps`` was told ``Allow: POST``, though ``GET`` is served there too) and those
    of every route of the service's routers, and ``HEAD`` wherever ``GET`` is (:mod:`burden.service.edges`
    answers it)."""
    from .routes import ROUTERS  # the routes import this module

    methods = {method.strip() for method in named.split(",") if method.strip()}
    for route in (route for router in ROUTERS for route in router.routes):
        if route.matches(request.scope)[0] is not Match.NONE:
            methods |= route.methods
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


async def service_faulted(request: Request, exc: ServiceFault) -> JSONResponse:
    item = {"field": exc.field, "reason": exc.reason, "type": exc.kind, "since": exc.since,
            "retry_after_s": exc.retry_after_s}
    item = {k: v for k, v in item.items() if v is not None}
    headers = None if exc.retry_after_s is None else {"Retry-After": str(exc.retry_after_s)}
    log.warning("service_fault", request_id=request_id(request), kind=exc.kind, reason=exc.reason)
    request.app.state.metrics.faults.labels(exc.kind).inc()
    return error_answer(request, 503, [item], exc.kind, headers)


async def pool_exhausted(request: Request, exc: PoolTimeout) -> JSONResponse:
    return await service_faulted(request, ConnectionsBusy(
        "database", f"every connection to the dump log stayed in use past the pool's timeout ({exc.args[0]})"))


def internal_error(request: Request, exc: Exception) -> JSONResponse:
    """The 500 of an unexpected exception, logged with its traceback. Sent by the request-log
    middleware (:mod:`burden.service.logs`), so that it carries the request id and the connection
    is kept like after any other answer."""
    log.error("internal_error", request_id=request_id(request), path=request.url.path, exc_info=exc)
    item = {"field": "body", "reason": "internal error; see the service log", "type": "internal_error"}
    return JSONResponse({"detail": [item], "request_id": request_id(request)}, status_code=500)


def install(app: FastAPI):
    app.add_exception_handler(RequestValidationError, validation_failed)
    app.add_exception_handler(BurdenError, domain_refused)
    app.add_exception_handler(ServiceFault, service_faulted)
    app.add_exception_handler(PoolTimeout, pool_exhausted)
    app.add_exception_handler(ApiError, api_refused)
    app.add_exception_handler(HTTPException, http_refused)
