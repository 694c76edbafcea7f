"""The web service: :func:`create_app` builds the FastAPI app for a :class:`Settings`.

One process serves one furnace: one engine, one in-memory burden state rebuilt from the dump log
at start, sessions from a FastAPI dependency. CPU-heavy endpoints are plain ``def`` (they run in
the thread pool), except that ``/v1/corrections`` runs scenes that take about a millisecond on
the event loop (see ``routes/corrections.py``); dumps are serialised by the state's lock.
"""

from __future__ import annotations

from contextlib import asynccontextmanager
from importlib import metadata

import anyio
import structlog
from fastapi import FastAPI
from fastapi_offline import FastAPIOffline
from sqlalchemy.engine import make_url

from burden.model import Scene, default_furnace, load_furnace

from . import config as settings_module
from . import errors, present
from .body_limit import BodyLimit
from .config import Settings, unknown_variables
from .db import Database
from .logs import RequestLog
from .metrics import Metrics
from .routes import ROUTERS
from .state import DUMP_OUTPUTS, FurnaceState

log = structlog.get_logger("burden.service")

DESCRIPTION = """Corrected chute angles and the ore/coke profile per dump for the level-2 system;
every dump is logged (SQLite by default) before it is answered. Units are in the field names."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for ``settings`` (the ``BURDEN_*`` environment when omitted).

    The furnace file and the dump scene are checked here, so a bad setting fails at start with
    the model's message. The database is migrated and the state rebuilt in the lifespan.
    """
    settings = settings or settings_module.settings()
    config = default_furnace() if settings.furnace_file is None else load_furnace(settings.furnace_file)
    scene = Scene.build(settings.dump_preset, settings.dump_effects, DUMP_OUTPUTS, settings.dump_numerics)
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        for name in unknown_variables():
            log.warning("unknown_setting", variable=name, hint="not a BURDEN_ setting; ignored")
        db = Database(settings.database_url(), settings.busy_timeout_ms)
        state = FurnaceState(config, scene, settings.snapshot_every, metrics)
        await anyio.to_thread.run_sync(db.upgrade)
        await anyio.to_thread.run_sync(state.rebuild, db)
        app.state.db, app.state.furnace_state = db, state
        app.state.furnace_document = present.furnace_answer(config, str(settings.furnace_file or "default"), state.key)
        log.info("started", furnace=config.name, database=_redacted(db.url), dumps_logged=state.view.dumps_logged,
                 api_key=settings.api_key is not None)
        try:
            yield
        finally:
            db.dispose()
            log.info("stopped")

    # FastAPIOffline: /docs and /redoc with Swagger UI and ReDoc served from the package, no CDN
    app = FastAPIOffline(title="burden", version=metadata.version("burden"), description=DESCRIPTION, lifespan=lifespan)
    app.state.settings, app.state.config, app.state.metrics = settings, config, metrics
    app.state.chains = {}
    errors.install(app)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(RequestLog, metrics=metrics)  # added last: outermost, so it sees every answer
    for router in ROUTERS:
        app.include_router(router)
    return app


def _redacted(url: str) -> str:
    """A database URL without its password."""
    return make_url(url).render_as_string(hide_password=True)
