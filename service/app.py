"""The web service: :func:`create_app` builds the FastAPI app for a :class:`Settings`.

One process serves one furnace: one engine, one in-memory burden state rebuilt from the dump log
at start (:mod:`burden.service.startup`), sessions from a FastAPI dependency. What-ifs
(``/v1/trajectories``, costly ``/v1/corrections``, plots) run in a bounded executor of their own
(:mod:`burden.service.whatif`), except that ``/v1/corrections`` runs scenes that take about a
millisecond on the event loop (see ``routes/corrections.py``); dumps run in the default thread
pool and are serialised by the state's lock.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import asynccontextmanager
from importlib import metadata

import anyio
from fastapi import FastAPI
from fastapi_offline import FastAPIOffline

from burden.model import Scene
from burden.model.errors import BurdenError

from . import config as settings_module
from . import errors, startup
from .body_limit import BodyLimit
from .config import Settings
from .edges import HeadAsGet
from .furnace_input import FURNACE_SETTING, read_furnace
from .hosts import AllowedHosts
from .logs import RequestLog
from .metrics import Metrics
from .page_headers import PageHeaders
from .routes import ROUTERS
from .state import DUMP_OUTPUTS
from .whatif import RecentPlots, WhatIfs

DESCRIPTION = """Corrected chute angles and the ore/coke profile per dump for the level-2 system;
every dump is logged (SQLite by default) before it is answered. Units are in the field names."""


DUMP_SCENE_SETTINGS = {"scene.preset": "BURDEN_DUMP_PRESET", "scene.effects": "BURDEN_DUMP_EFFECTS",
                       "scene.numerics": "BURDEN_DUMP_NUMERICS", "numerics": "BURDEN_DUMP_NUMERICS"}
"""The setting of each part of the dump scene, by the model's name of the part."""


def dump_scene(settings: Settings) -> Scene:
    """The scene every dump runs; a part the model refuses is named by its ``BURDEN_DUMP_*`` setting,
    and a key of it after the setting (``bad setting: BURDEN_DUMP_EFFECTS: landing: ...``)."""
    try:
        return Scene.build(settings.dump_preset, settings.dump_effects, DUMP_OUTPUTS, settings.dump_numerics)
    except BurdenError as exc:
        part, key = exc.field, ""
        if part not in DUMP_SCENE_SETTINGS:
            part, _, key = part.rpartition(".")
        if part not in DUMP_SCENE_SETTINGS:
            raise
        raise BurdenError(f"bad setting: {DUMP_SCENE_SETTINGS[part]}", f"{key}: {exc.reason}" if key else exc.reason) \
            from None


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for ``settings`` (the ``BURDEN_*`` environment when omitted).

    The furnace file and the dump scene are checked here, so a bad setting fails at start with
    the model's message. The dump log is opened by :func:`burden.service.startup.open_service`:
    by ``burden serve`` before it listens, else in the lifespan.
    """
    settings = settings or settings_module.settings()
    config = read_furnace(settings.furnace_file, FURNACE_SETTING)
    scene = dump_scene(settings)
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if app.state.db is None:
            await anyio.to_thread.run_sync(startup.open_service, app)
        try:
            yield
        finally:
            startup.close_service(app)

    # FastAPIOffline: /docs and /redoc with Swagger UI and ReDoc served from the package, no CDN
    app = FastAPIOffline(title="burden", version=metadata.version("burden"), description=DESCRIPTION, lifespan=lifespan,
                         redirect_slashes=False)  # a redirect would be built from the Host header
    app.state.settings, app.state.config, app.state.scene, app.state.metrics = settings, config, scene, metrics
    app.state.db = app.state.furnace_state = None
    app.state.chains = {}
    app.state.whatifs = WhatIfs(settings.whatif_workers, settings.whatif_queue, metrics)
    app.state.plots = RecentPlots(settings.plots_kept)
    errors.install(app)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes,
                       routes=[route for router in ROUTERS for route in router.routes])
    app.add_middleware(HeadAsGet)
    app.add_middleware(PageHeaders)
    hosts = settings.answered_hosts()
    if hosts is not None:
        app.add_middleware(AllowedHosts, hosts=hosts)
    app.add_middleware(RequestLog, metrics=metrics)  # added last: outermost, so it sees every answer
    for router in ROUTERS:
        app.include_router(router)
    app.openapi = with_page_limit(app.openapi, settings.max_page)
    return app


def with_page_limit(openapi: Callable[[], dict], max_page: int) -> Callable[[], dict]:
    """``app.openapi`` with the ``maximum`` of ``GET /v1/dumps``'s ``limit``, which only the settings
    know (``BURDEN_MAX_PAGE``), declared."""
    def declared() -> dict:
        schema = openapi()  # built once and cached by FastAPI
        for parameter in schema["paths"]["/v1/dumps"]["get"]["parameters"]:
            if parameter["name"] == "limit":
                parameter["schema"]["maximum"] = max_page
        return schema

    return declared
