"""A limit on the request body: pure ASGI, counting bytes as they arrive.

A declared ``Content-Length`` over the limit is refused before anything is read; a chunked body
(no length) is counted as it streams in and refused as soon as it passes the limit. Either way
the answer is the service's JSON 413.
"""

from __future__ import annotations

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.requests import Request

from . import errors


def too_large() -> HTTPException:
    return HTTPException(413, "Content Too Large")


class BodyLimit:
    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = Headers(scope=scope).get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            response = await errors.http_refused(Request(scope, receive), too_large())
            response.headers["Connection"] = "close"
            await response(scope, receive, send)
            return
        received = 0

        async def counted():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise too_large()  # FastAPI re-raises it from the body read: our 413 handler answers
            return message

        await self.app(scope, counted, send)
