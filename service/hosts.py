"""The Host header checked against the names the service answers to (``BURDEN_ALLOWED_HOSTS``).

A page of another site, open in a browser on the plant network, can make its own host name resolve
to this server's address (DNS rebinding) and then read the log and, without an API key, post dumps:
the browser takes the service for that site. Its requests still carry the site's name in Host,
so a service that answers only to its own names refuses them. A request without a Host header
(HTTP/1.0) is no browser's and is let through.
"""

from __future__ import annotations

from starlette.datastructures import Headers
from starlette.requests import Request

from . import errors


def host_name(value: str) -> str:
    """The name in a Host header's value, lower case, without the port or an IPv6 address's brackets."""
    value = value.strip().lower()
    if value.startswith("[") and "]" in value:
        return value[1:value.index("]")]
    name = value.rsplit(":", 1)[0] if value.count(":") == 1 else value
    return name.rstrip(".")


def _refusal(given: list[str], hosts: frozenset[str]) -> errors.ApiError | None:
    if len(given) > 1:
        return errors.ApiError(400, "Host", f"is given {len(given)} times: give it once", "host_repeated",
                               loc=["header", "host"])
    name = host_name(given[0])
    if name in hosts:
        return None
    return errors.ApiError(400, "Host", (
        f"names {name!r}, which this service does not answer to (it answers to {', '.join(sorted(hosts))}): a page "
        "of another site may be reaching it under a name of its own; if this is the server's name, add it to "
        "BURDEN_ALLOWED_HOSTS (names between commas; * for any)"), "host_not_allowed", loc=["header", "host"])


class AllowedHosts:
    """Pure ASGI: a request whose Host names none of ``hosts`` gets the service's JSON 400."""

    def __init__(self, app, hosts: frozenset[str]):
        self.app, self.hosts = app, hosts

    async def __call__(self, scope, receive, send):
        given = Headers(scope=scope).getlist("host") if scope["type"] == "http" else []
        refusal = _refusal(given, self.hosts) if given else None
        if refusal is None:
            await self.app(scope, receive, send)
            return
        response = await errors.api_refused(Request(scope, receive), refusal)
        await response(scope, receive, send)
