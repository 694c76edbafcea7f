"""HEAD answered as GET: FastAPI's routes take only the methods they declare, so a ``HEAD`` on a
``GET`` route would be a 405. Pure ASGI: the request is routed as ``GET`` and the answer's body
is dropped (its headers, ``Content-Length`` among them, are the GET's).

The app is given a copy of the scope with the method ``GET``: the server's own scope keeps
``HEAD``, since uvicorn reads it to know that the answer has no body (with ``GET`` there it
waits for ``Content-Length`` bytes, logs an error and drops the connection), and so does the
request log, which counts the method as it was sent.
"""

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

        as_get = {**scope, "method": "GET"}  # "state" is the same dict: the request id, the refusal
        try:
            await self.app(as_get, receive, without_body)
        finally:
            # What routing added (the route, its path parameters) is the request log's too.
            scope.update((key, value) for key, value in as_get.items() if key != "method")
