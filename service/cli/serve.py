"""``burden serve``: the REST service for the level-2 system (uvicorn, one process)."""

from __future__ import annotations

import contextlib
import re
from typing import Annotated

import typer

from burden.model.errors import BurdenError

from .app import app
from .options import fail

STARTUP_FAILURE = 3
"""The status of a start that failed inside uvicorn (its lifespan), as ``uvicorn.run`` ends it."""
OPTIONS = {"host": "--host", "port": "--port", "db": "--db", "furnace_file": "--furnace"}
"""The setting each option of ``burden serve`` gives."""


@app.command()
def serve(
    host: Annotated[str | None, typer.Option("--host", help="Address to listen on [BURDEN_HOST, 127.0.0.1].")] = None,
    port: Annotated[int | None, typer.Option(
        "--port", help="Port [BURDEN_PORT, 8000]; 0: one the system picks, logged in the \"listening\" line.")] = None,
    db: Annotated[str | None, typer.Option(
        "--db", help="SQLite file or SQLAlchemy URL [BURDEN_DB, burden.db].")] = None,
    furnace: Annotated[str | None, typer.Option(  # not a Path: the path "" would be the current folder
        "--furnace", help="Furnace TOML file [BURDEN_FURNACE_FILE].")] = None,
):
    """Serve the REST API; every setting can also come from a BURDEN_* variable (see docs/service.md).

    The dump log is held, checked and replayed before the port is opened: a setting, a furnace
    file, a database or a log that cannot be used, a port in use or a host that is no address of
    this machine ends the command with "error: <what>: <why>" and status 2.
    """
    import uvicorn
    from pydantic import ValidationError
    from pydantic_settings import SettingsError

    from ..app import create_app
    from ..config import Settings
    from ..connections import guarded_protocol
    from ..errors import LogRefused
    from ..logs import configure_logging
    from ..startup import close_service, listening_sockets, open_service

    given = dict(zip(OPTIONS, (host, port, db, furnace)))
    overrides = {k: v for k, v in given.items() if v is not None}
    try:
        settings = Settings(**overrides)
        secret = settings.api_key.get_secret_value() if settings.api_key else None
        configure_logging(settings.log_level, secrets=[secret])
        web = create_app(settings)
        open_service(web)
    except ValidationError as exc:
        problems = "; ".join(f"{_setting_name(e['loc'], overrides)}: {setting_reason(e)}" for e in exc.errors())
        fail(f"bad setting: {problems}")
    except SettingsError as exc:  # a JSON-valued setting that is not JSON
        named = re.search(r'field "(\w+)"', str(exc))
        fail(f"bad setting: BURDEN_{named[1].upper() if named else '?'}: not valid JSON: {exc.__cause__ or exc}")
    except (BurdenError, LogRefused) as exc:
        fail(exc)
    try:
        sockets = listening_sockets(settings.host, settings.port)
    except BurdenError as exc:
        close_service(web)
        fail(exc)
    server = uvicorn.Server(uvicorn.Config(
        web, host=settings.host, port=settings.port, log_config=None, access_log=False, timeout_graceful_shutdown=10,
        http=guarded_protocol(settings.header_timeout_s, settings.max_connections)))
    with contextlib.suppress(KeyboardInterrupt):  # uvicorn re-raises a SIGINT it shut down on, as uvicorn.run
        server.run(sockets=sockets)  # bound above: uvicorn would only log a failed bind, and exit 3
    if not server.started:
        raise typer.Exit(STARTUP_FAILURE)


def _setting_name(loc: tuple, overrides: dict) -> str:
    """The option a refused setting was given by, else its ``BURDEN_*`` variable."""
    field = ".".join(map(str, loc))
    return OPTIONS[field] if field in overrides else f"BURDEN_{field.upper()}"


def setting_reason(error: dict) -> str:
    """The reason for a refused setting as a request's (:func:`~burden.service.errors.type_reason`: the
    value it got), and how to write it where the value carries a unit or is a whole number written as a
    float (:func:`~burden.service.config.unit_slip`). The API key is never shown."""
    from ..config import unit_slip
    from ..errors import pydantic_reason, type_reason

    value, field = error.get("input"), str(error["loc"][0])
    if field == "api_key":
        return pydantic_reason(error)
    slip = unit_slip(field, value, whole=error["type"] == "int_parsing") if isinstance(value, str) else None
    return type_reason(error) + (f": {slip}" if slip else "")
