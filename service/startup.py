"""Opening and closing the service's dump log and burden state, before it takes requests.

``burden serve`` opens them before uvicorn listens, so that a log it cannot serve ends the
command with the reason and exit status 2 (uvicorn would end a failed lifespan with status 3);
an app whose log is not open yet (an in-process test client) opens it in its lifespan.
"""

from __future__ import annotations

import structlog
from fastapi import FastAPI

from . import present
from .config import unknown_variables
from .db import open_log
from .errors import LogRefused, ServiceFault
from .state import FurnaceState

log = structlog.get_logger("burden.service")


def open_service(app: FastAPI):
    """Hold, check and migrate the log, then rebuild the burden state from it.

    Raises :class:`~burden.service.errors.LogRefused` naming the log and why.
    """
    settings = app.state.settings
    for name in unknown_variables():
        log.warning("unknown_setting", variable=name, hint="not a BURDEN_ setting; ignored")
    db = open_log(settings.database_url(), settings.busy_timeout_ms)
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
