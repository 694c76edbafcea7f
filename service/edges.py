"""HEAD answered as GET: FastAPI's routes take only the methods they declare, so a ``HEAD`` on a
``GET`` route would be a 405. Pure ASGI: the request is routed as ``GET`` and the answer's body
is dropped (its headers, ``Content-Length`` among them, are the GET's)."""

from __future__ import annotations


class HeadAsGet:
    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return

        async def without_body(message):
            if message["type"] == "http.response.body":
                message = {**message, "body": b""}
            await send(message)

        scope["method"] = "GET"
        try:
            await self.app(scope, receive, without_body)
        finally:
            scope["method"] = "HEAD"  # the request log counts the method as it was sent
