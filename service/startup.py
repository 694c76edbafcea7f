"""Opening and closing the service's dump log and burden state, and its listening sockets,
before it takes requests.

``burden serve`` opens them before uvicorn listens, so that a log it cannot serve ends the
command with the reason and exit status 2 (uvicorn would end a failed lifespan with status 3);
an app whose log is not open yet (an in-process test client) opens it in its lifespan. It then
binds its sockets itself (:func:`listening_sockets`) and hands them to uvicorn, so that a port in
use or a host that is no address of the machine is also ``error: --port: ...`` and status 2
(uvicorn only logs a failed bind and exits with status 3).
"""

from __future__ import annotations

import errno
import socket

import structlog
from fastapi import FastAPI
from sqlalchemy.exc import DBAPIError

from burden.model.errors import BurdenError, shown

from . import present
from .config import database_problem, nearest_setting, unknown_variables
from .db import log_name, open_log
from .errors import LogRefused, ServiceFault
from .state import FurnaceState

log = structlog.get_logger("burden.service")

BACKLOG = 2048
"""Connections waiting to be accepted (uvicorn's default ``backlog``)."""


def open_service(app: FastAPI):
    """Hold, check and migrate the log, then rebuild the burden state from it.

    Raises :class:`~burden.service.errors.LogRefused` naming the log and why (``--db`` when the
    database's URL cannot be used here: an unknown dialect, a driver that is not installed).
    """
    settings = app.state.settings
    for name in unknown_variables():
        nearest = nearest_setting(name)
        log.warning("unknown_setting", variable=name,
                    hint="not a BURDEN_ setting; ignored" + (f": did you mean {nearest}?" if nearest else ""))
    url = settings.database_url()
    problem = database_problem(url)
    if problem is not None:
        raise LogRefused("--db", problem)
    try:
        db = open_log(url, settings.busy_timeout_ms)
    except DBAPIError as exc:
        if url.startswith("sqlite"):  # SQLite's faults are refused by open_log; any other error is a bug
            raise
        raise LogRefused(log_name(url), f"cannot use the database: {exc.orig}; check that it runs, can be "
                                        "reached and lets this user in (--db or BURDEN_DB)") from None
    state = FurnaceState(app.state.config, app.state.scene, settings.snapshot_every, app.state.metrics)
    try:
        state.rebuild(db)
    except ServiceFault as exc:
        db.dispose()
        raise LogRefused(db.name, exc.reason) from None
    app.state.db, app.state.furnace_state = db, state
    app.state.furnace_document = present.furnace_answer(app.state.config, str(settings.furnace_file or "default"),
                                                        state.key)
    log.info("started", furnace=app.state.config.name, database=db.name, dumps_logged=state.view.dumps_logged,
             api_key=settings.api_key is not None)


def close_service(app: FastAPI):
    """Dispose of the database's connections and release the log's lock."""
    if app.state.db is not None:
        app.state.db.dispose()
        app.state.db = None
        log.info("stopped")


def listening_sockets(host: str, port: int, backlog: int = BACKLOG) -> list[socket.socket]:
    """Sockets listening on ``host``:``port``, for ``uvicorn.Server.run(sockets=...)``.

    Bound as asyncio's ``create_server(host=..., port=...)`` would bind them (every address the
    name resolves to, ``SO_REUSEADDR``, IPv6 sockets IPv6-only), and listening before they are
    handed over, so that no other process can take the port in between. Port 0 is a port the
    system picks, the same for every address; the ``listening`` log line names the port bound
    (``port``), so that whoever started the process can read it. Raises
    :class:`~burden.model.errors.BurdenError` naming ``--host`` or ``--port`` and why.
    """
    try:
        found = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as exc:  # UnicodeError: a label over 63 characters, or an empty one
        why = exc.strerror if isinstance(exc, socket.gaierror) else f"not a host name: {exc}"
        raise BurdenError("--host", f"{shown(host)} is neither an address of this machine nor a name it can resolve "
                                    f"({why}); give one such as 127.0.0.1, or 0.0.0.0 for every "
                                    "interface (--host or BURDEN_HOST)") from None
    sockets: list[socket.socket] = []
    try:
        for family, kind, proto, _, found_address in dict.fromkeys(found):
            sock = socket.socket(family, kind, proto)
            sockets.append(sock)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6 and hasattr(socket, "IPPROTO_IPV6"):
                sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            address = (found_address[0], port, *found_address[2:])
            try:
                sock.bind(address)
                sock.listen(backlog)
            except OSError as exc:
                raise listen_refusal(address, port, exc) from None
            port = sock.getsockname()[1]  # port 0: the one the system gave, for the other addresses too
    except BaseException:
        for sock in sockets:
            sock.close()
        raise
    log.info("listening", host=host, port=port, addresses=[endpoint(sock.getsockname()) for sock in sockets])
    return sockets


def endpoint(address: tuple) -> str:
    """``host:port``, with an IPv6 address in brackets."""
    host, port = address[0], address[1]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def listen_refusal(address: tuple, port: int, exc: OSError) -> BurdenError:
    """The option a failed bind or listen is about, and what to do."""
    where = endpoint(address)
    if exc.errno == errno.EADDRINUSE:
        return BurdenError("--port", f"{where} is already in use ({exc.strerror}): another program listens there; "
                                     "stop it, or choose another port (--port or BURDEN_PORT)")
    if exc.errno == errno.EADDRNOTAVAIL:
        return BurdenError("--host", f"{address[0]} is not an address of this machine ({exc.strerror}); give one "
                                     "of its addresses, 127.0.0.1, or 0.0.0.0 for every interface (--host or "
                                     "BURDEN_HOST)")
    if exc.errno in (errno.EACCES, errno.EPERM) and port < 1024:
        return BurdenError("--port", f"cannot listen on {where} ({exc.strerror}): ports below 1024 need "
                                     "privileges; choose 1024 or above (--port or BURDEN_PORT)")
    return BurdenError("--host/--port", f"cannot listen on {where} ({exc.strerror or exc}) (--host, --port or "
                                        "BURDEN_HOST, BURDEN_PORT)")
