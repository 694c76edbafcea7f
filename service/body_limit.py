"""A limit on the request body: pure ASGI, counting bytes as they arrive.

A declared ``Content-Length`` over the limit is refused before the app reads anything; a chunked
body (no length) is counted as it streams in and refused as soon as it passes the limit. Either
way the answer is the service's JSON 413, and the rest of the body is read and dropped first
(up to :data:`DRAIN_BYTES` within :data:`DRAIN_SECONDS`): a server that answers and closes while
the client is still sending makes the client's TCP stack see a reset, and the client may never
read the 413. A body past that bound is answered with ``Connection: close`` instead; so is one
whose client waits for ``100 Continue`` (it sends nothing more). A body refused before routing
is given the route the router would take (:func:`route_of`), so that the metrics and the log
line name its template as for any other refusal.
"""

from __future__ import annotations

from collections.abc import Sequence

import anyio
from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.routing import BaseRoute, Match

from . import errors

DRAIN_BYTES = 64 * 1024 * 1024
DRAIN_SECONDS = 10.0


def too_large(drained: bool) -> HTTPException:
    return HTTPException(413, "Content Too Large", headers=None if drained else {"Connection": "close"})


async def drain(receive, received: int) -> bool:
    """Read and drop the rest of a request body; whether it all arrived within the bounds."""
    with anyio.move_on_after(DRAIN_SECONDS):
        while received <= DRAIN_BYTES:
            message = await receive()
            if message["type"] != "http.request":
                return False
            received += len(message.get("body", b""))
            if not message.get("more_body", False):
                return True
    return False


def route_of(routes: Sequence[BaseRoute], scope) -> BaseRoute | None:
    """The route a router of ``routes`` takes for the request: the first that matches its path and
    method, else the first that matches its path (answered 405), else ``None``."""
    partial = None
    for route in routes:
        match, _ = route.matches(scope)
        if match is Match.FULL:
            return route
        if match is Match.PARTIAL and partial is None:
            partial = route
    return partial


class BodyLimit:
    def __init__(self, app, max_bytes: int, routes: Sequence[BaseRoute]):
        self.app, self.max_bytes, self.routes = app, max_bytes, routes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        declared = headers.get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            route = route_of(self.routes, scope)
            if route is not None:
                scope["route"] = route  # as the router would set it
            waits = headers.get("expect", "").lower() == "100-continue"
            drained = not waits and int(declared) <= DRAIN_BYTES and await drain(receive, 0)
            response = await errors.http_refused(Request(scope, receive), too_large(drained))
            await response(scope, receive, send)
            return
        received = 0

        async def counted():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    more = message.get("more_body", False)
                    # FastAPI re-raises it from the body read: our 413 handler answers
                    raise too_large(not more or await drain(receive, received))
            return message

        await self.app(scope, counted, send)
