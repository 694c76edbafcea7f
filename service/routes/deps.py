"""Dependencies shared by the routers: the app's state, its database, the reading of a JSON body
(:class:`JsonRoute`) and the API key check of writes.

The trivial ones are ``async`` so that FastAPI does not hand them to the thread pool."""

from __future__ import annotations

import hmac
import json
import sys
from collections import Counter
from collections.abc import Callable, Coroutine
from typing import Annotated, Any

from fastapi import Depends, Request, Response
from fastapi.dependencies.models import Dependant
from fastapi.routing import APIRoute
from fastapi.security import APIKeyHeader
from sqlalchemy.orm import Session

from burden.model import BurdenChain, Scene
from burden.model.errors import shown

from ..answers import ErrorAnswer
from ..db import Database, read_session
from ..errors import ApiError, NotUtf8, RepeatedKeys
from ..schemas import TrajectoryScene
from ..state import FurnaceState

api_key_header = APIKeyHeader(name="X-API-Key", auto_error=False,
                              description="Needed by POST /v1/dumps and POST /v1/dumps/{dump_id}/void when the "
                                          "service has an API key.")

REFUSALS = {
    401: "X-API-Key missing or wrong (only when the service has an API key).",
    404: "No such dump.",
    409: "This dump_id was logged with another body; the reason names the differing fields.",
    413: "The body exceeds the configured size (BURDEN_MAX_BODY_BYTES).",
    415: "The body is sent with a Content-Encoding (gzip, say): bodies are read uncompressed.",
    422: "Invalid input, or refused by the model: the field and the reason.",
    503: "A fault of the service, not of the request (the dump log's storage, a damaged log, the what-if "
         "executor full); Retry-After where a retry can help.",
}


RETRY_AFTER = {"Retry-After": {"description": "Seconds to wait before a retry; absent where a retry cannot help.",
                               "schema": {"type": "integer"}}}


def refusals(*codes: int) -> dict:
    """OpenAPI entries for the error answers a route can give."""
    entries = {code: {"model": ErrorAnswer, "description": REFUSALS[code]} for code in codes}
    if 503 in entries:
        entries[503]["headers"] = RETRY_AFTER
    return entries


async def furnace_state(request: Request) -> FurnaceState:
    return request.app.state.furnace_state


async def database(request: Request) -> Database:
    return request.app.state.db


State = Annotated[FurnaceState, Depends(furnace_state)]
Db = Annotated[Database, Depends(database)]
ReadSession = Annotated[Session, Depends(read_session)]


def check_api_key(request: Request):
    """With an API key configured, refuse a request without it (compared in constant time)."""
    expected = request.app.state.settings.api_key
    if expected is None:
        return
    keys = request.headers.getlist(api_key_header.model.name)
    if len(keys) > 1:
        raise ApiError(401, "X-API-Key", f"is given {len(keys)} times: give it once", "unauthorized",
                       loc=["header", "x-api-key"])
    if not keys or not hmac.compare_digest(keys[0].encode(), expected.get_secret_value().encode()):
        raise ApiError(401, "X-API-Key", "missing or wrong API key", "unauthorized", loc=["header", "x-api-key"])


BYTE_ORDER_MARK = "\ufeff"


def parse_json(body: bytes) -> Any:
    """A request body as JSON, as FastAPI reads it, but for three things. It must be UTF-8 (RFC 8259,
    section 8.1), a byte order mark ignored: one in UTF-16 or UTF-32 raises :class:`NotUtf8` (``json``
    reads those too), and one with a byte UTF-8 cannot have (an encoded surrogate half among them)
    raises :class:`UnicodeDecodeError`. An object that gives a key twice raises
    :class:`RepeatedKeys`, naming where (``json`` keeps the last value silently: a
    ``batch_mass_kg`` sent twice, in t and then in kg, would be logged with one of them). An integer
    with more digits than Python reads (``sys.get_int_max_str_digits()``) is read as the largest it
    reads, of its sign, so that its field refuses it as out of range, as it does 10**30, instead of
    the whole body failing with advice for the server's code."""
    encoding = json.detect_encoding(body)
    if not encoding.startswith("utf-8"):
        raise NotUtf8(encoding)
    repeats = []  # keeps each object alive, so that no other takes its id

    def object_of(pairs: list[tuple[str, Any]]) -> dict:
        value = dict(pairs)
        if len(value) < len(pairs):
            counts = Counter(key for key, _ in pairs)
            repeats.append((value, [key for key, n in counts.items() if n > 1]))
        return value

    data = json.loads(body.decode().removeprefix(BYTE_ORDER_MARK), object_pairs_hook=object_of, parse_int=integer)
    if repeats:
        raise RepeatedKeys(list(repeated_at(data, ("body",), {id(value): keys for value, keys in repeats})))
    return data


def integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:  # too many digits
        largest = int("9" * sys.get_int_max_str_digits())
        return -largest if text.startswith("-") else largest


def repeated_at(value: Any, loc: tuple, repeats: dict[int, list[str]]):
    """The locations of the repeated keys of ``value`` (found at ``loc``) and of the values within it."""
    if isinstance(value, dict):
        yield from (loc + (key,) for key in repeats.get(id(value), ()))
        items = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    else:
        return
    for key, item in items:
        yield from repeated_at(item, loc + (key,), repeats)


class StrictQuery(APIRoute):
    """A route that refuses a query parameter it declares given more than once (``limit=5&limit=7``),
    and one it does not declare (``limt=5``, ``POST /v1/dumps?dry_run=1``): FastAPI would read the
    last value, or none, silently, and what the sender meant is ambiguous. The class of every
    ``/v1`` route; probes, scrapers and browsers, which add parameters of their own, get the
    others."""

    def __init__(self, path: str, endpoint: Callable[..., Any], *, responses: dict | None = None, **kwargs):
        super().__init__(path, endpoint, responses={**refusals(422), **(responses or {})}, **kwargs)

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        declared = set(query_names(self.dependant))

        async def checked(request: Request) -> Response:
            counts = Counter(name for name, _ in request.query_params.multi_items() if name in declared)
            repeated = next((name for name, n in counts.items() if n > 1), None)
            if repeated is not None:
                raise ApiError(422, repeated, f"is given {counts[repeated]} times in the query: the service would "
                               "read one of them silently, and which one was meant is ambiguous; give it once",
                               "repeated_parameter", loc=["query", repeated])
            unknown = next((name for name, _ in request.query_params.multi_items() if name not in declared), None)
            if unknown is not None:
                raise ApiError(422, unknown, "is not a query parameter of this route", "extra_forbidden",
                               loc=["query", unknown], valid=sorted(declared))
            return await handler(request)

        return checked


def query_names(dependant: Dependant):
    """The names of the query parameters of a route's dependant, its dependencies' included."""
    yield from (param.alias for param in dependant.query_params)
    for dependency in dependant.dependencies:
        yield from query_names(dependency)


class JsonRequest(Request):
    async def json(self) -> Any:
        return parse_json(await self.body())


class JsonRoute(StrictQuery):
    """A route whose JSON body is read by :func:`parse_json`; FastAPI answers what it raises as a
    400 whose cause it is, which :func:`burden.service.errors.http_refused` turns into the 422. A body
    sent with a ``Content-Encoding`` is refused 415 before it is read: it would be read as it came, so
    that a gzipped one would be told to come as UTF-8, and one whose coding is unknown here read as if
    it had none. Its query is held as :class:`StrictQuery` holds it."""

    def __init__(self, path: str, endpoint: Callable[..., Any], *, responses: dict | None = None, **kwargs):
        super().__init__(path, endpoint, responses={**refusals(415), **(responses or {})}, **kwargs)

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def parsed(request: Request) -> Response:
            given = request.headers.getlist("content-encoding")
            # every header counts; an empty list of codings is none (RFC 9110 5.6.1)
            if any(c.strip().lower() not in ("identity", "") for value in given for c in value.split(",")):
                raise ApiError(415, "Content-Encoding", f"the body is read uncompressed: send it without "
                               f"Content-Encoding (got {shown(', '.join(given), quoted=False)})", "content_encoding",
                               loc=["header", "content-encoding"])
            return await handler(JsonRequest(request.scope, request.receive))

        return parsed


class KeyedWrite(JsonRoute):
    """A write route: its API key is checked before its body is read, so that a caller without the
    key costs no parsing and learns nothing about the body. Declare ``Security(api_key_header)``
    on the route for the OpenAPI document."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def keyed(request: Request) -> Response:
            check_api_key(request)
            return await handler(request)

        return keyed


KEPT_CHAINS = 64
"""Scenes whose chains are kept (``constant_k`` is a float, so scenes are not a finite set)."""


def chain_for(request: Request, scene: TrajectoryScene, outputs=("angles",)) -> BurdenChain:
    """A chain on the app's furnace for a request's scene (validated by the model).

    Chains are kept per scene, so a scene's validation and its streams are paid once, not on
    every request; past :data:`KEPT_CHAINS` scenes the cache starts afresh.
    """
    overrides = scene.effects.overrides()
    correction = getattr(scene, "correction", None)
    numerics = scene.numerics.overrides() if hasattr(scene, "numerics") else {}
    key = (scene.preset, tuple(sorted(overrides.items())), tuple(outputs), correction, tuple(sorted(numerics.items())))
    chains = request.app.state.chains
    if key not in chains:
        if len(chains) >= KEPT_CHAINS:
            chains.clear()
        chains[key] = BurdenChain(request.app.state.config,
                                  Scene.build(scene.preset, overrides, outputs, numerics, correction=correction))
    return chains[key]
