"""Structured logs: JSON lines through structlog, one per request with its request id.

The standard library's loggers (uvicorn's among them) go through the same JSON renderer. Request
headers are never logged, and any string equal to a configured secret is masked as well. The
request line runs the same processors, built once, straight to the handler's stream
(:class:`RequestLines`).
"""

from __future__ import annotations

import logging
import re
import sys
import time
import uuid

import structlog
from starlette.datastructures import MutableHeaders
from starlette.requests import Request

from . import errors
from .metrics import Metrics

REQUEST_ID_HEADER = "X-Request-ID"
REQUEST_ID = re.compile(r"^[A-Za-z0-9._:-]{1,128}$")
MASK = "***"

LOGGER_NAME = "burden.service"
log = structlog.get_logger(LOGGER_NAME)


def masking(secrets):
    """A processor that masks every occurrence of ``secrets`` in string values."""
    secrets = [s for s in secrets if s]

    def mask(_logger, _name, event: dict) -> dict:
        for key, value in event.items():
            if isinstance(value, str):
                for secret in secrets:
                    value = value.replace(secret, MASK)
                event[key] = value
        return event

    return mask


def configure_logging(level: str = "info", secrets=(), stream=None):
    """JSON lines on ``stream`` (stderr by default) for structlog and the standard library."""
    shared = [structlog.contextvars.merge_contextvars, structlog.stdlib.add_log_level,
              structlog.stdlib.add_logger_name, structlog.processors.TimeStamper(fmt="iso", utc=True)]
    rendering = [structlog.processors.format_exc_info, masking(secrets), structlog.processors.JSONRenderer()]
    structlog.configure(
        processors=shared + [structlog.stdlib.ProcessorFormatter.wrap_for_formatter],
        logger_factory=structlog.stdlib.LoggerFactory(),
        wrapper_class=structlog.stdlib.BoundLogger,
        cache_logger_on_first_use=True,
    )
    formatter = structlog.stdlib.ProcessorFormatter(
        foreign_pre_chain=shared,
        processors=[structlog.stdlib.ProcessorFormatter.remove_processors_meta, *rendering],
    )
    handler = logging.StreamHandler(stream or sys.stderr)
    handler.setFormatter(formatter)
    root = logging.getLogger()
    root.handlers = [handler]
    root.setLevel(level.upper())
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logging.getLogger(name).handlers = []
        logging.getLogger(name).propagate = True
    request_lines.configure(handler, shared + rendering)


class RequestLines:
    """The request log line: the processors of :func:`configure_logging`, run once per line and
    written to its handler's stream, without structlog's bound logger and the standard library's
    log record, which cost about three times as much (docs/speed.md). Before :func:`configure_logging`
    (an app served in-process), the line goes through structlog as configured.
    """

    def __init__(self):
        self.handler: logging.Handler | None = None
        self.processors: list = []

    def configure(self, handler: logging.Handler, processors: list):
        self.handler, self.processors = handler, processors

    def __call__(self, fields: dict):
        if self.handler is None:
            log.info("request", **fields)
            return
        logger = logging.getLogger(LOGGER_NAME)
        if not logger.isEnabledFor(logging.INFO):
            return
        line = {**fields, "event": "request"}
        for processor in self.processors:
            line = processor(logger, "info", line)
        handler = self.handler
        with handler.lock:
            try:
                handler.stream.write(line + handler.terminator)
                handler.flush()
            except (OSError, ValueError):  # as logging.StreamHandler.emit reports a stream it cannot write
                handler.handleError(logging.makeLogRecord({"msg": line}))


request_lines = RequestLines()


def _request_id(scope) -> str:
    for name, value in scope.get("headers", ()):
        if name == b"x-request-id":
            text = value.decode("latin-1")
            if REQUEST_ID.match(text):
                return text
    return uuid.uuid4().hex


class RequestLog:
    """Pure ASGI middleware: request id (taken from X-Request-ID or made), metrics, one log line.

    It also answers an unexpected exception (500 ``internal_error``) before the response has
    started, so that the 500 carries the request id and the connection is kept as after any
    answer (Starlette's outermost error middleware would answer and then let uvicorn drop it).
    """

    def __init__(self, app, metrics: Metrics):
        self.app, self.metrics = app, metrics

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request_id = _request_id(scope)
        scope.setdefault("state", {})["request_id"] = request_id
        status, started, method = None, time.perf_counter(), scope["method"]

        async def send_with_id(message):
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                MutableHeaders(scope=message).append(REQUEST_ID_HEADER, request_id)
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except Exception as exc:
            if status is not None:
                raise  # the answer has begun: only closing the connection can tell the client
            await errors.internal_error(Request(scope), exc)(scope, receive, send_with_id)
        finally:
            elapsed = time.perf_counter() - started
            route = getattr(scope.get("route"), "path", "unmatched")
            status = 500 if status is None else status
            self.metrics.observe_request(method, route, status, elapsed)
            client = scope.get("client")
            request_lines({"request_id": request_id, "method": method, "path": scope["path"], "route": route,
                           "status": status, "duration_ms": round(elapsed * 1000.0, 3),
                           "client": client[0] if client else None, "refused": scope["state"].get("refused")})
