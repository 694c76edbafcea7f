"""Headers of the pages a browser shows: a Content-Security-Policy on the operator page (``/ui``)
and the API docs (``/docs``, ``/redoc``), so that the browser itself loads nothing from another host
whatever a page or its scripts ask for (ReDoc's side menu asks for its logo from cdn.redoc.ly), and
frames, forms and ``<base>`` are refused. Pure ASGI: the headers are added to the answer's start.

The operator page holds no inline script or style. Swagger UI's page starts it with an inline
script and ReDoc writes its styles into ``<style>`` elements, so their policy allows inline ones,
still from this host only.
"""

from __future__ import annotations

LOCKED = "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
OPERATOR_PAGE = f"default-src 'self'; {LOCKED}"
DOCS = (f"default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
        f"img-src 'self' data: blob:; worker-src 'self' blob:; {LOCKED}")
POLICIES = {"/ui": OPERATOR_PAGE, "/ui/live": OPERATOR_PAGE, "/docs": DOCS, "/docs/oauth2-redirect": DOCS,
            "/redoc": DOCS}


class PageHeaders:
    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        policy = POLICIES.get(scope["path"]) if scope["type"] == "http" else None
        if policy is None:
            await self.app(scope, receive, send)
            return

        async def with_headers(message):
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []),
                                                  (b"content-security-policy", policy.encode()),
                                                  (b"x-content-type-options", b"nosniff")]}
            await send(message)

        await self.app(scope, receive, with_headers)
