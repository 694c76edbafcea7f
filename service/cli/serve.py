"""``burden serve``: the REST service for the level-2 system (uvicorn, one process)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from burden.model.errors import BurdenError

from .app import app


@app.command()
def serve(
    host: Annotated[str | None, typer.Option("--host", help="Address to listen on [BURDEN_HOST, 127.0.0.1].")] = None,
    port: Annotated[int | None, typer.Option("--port", help="Port [BURDEN_PORT, 8000].")] = None,
    db: Annotated[str | None, typer.Option("--db", help="SQLite file or SQLAlchemy URL [BURDEN_DB, burden.db].")] = None,
    furnace: Annotated[Path | None, typer.Option("--furnace", help="Furnace TOML file [BURDEN_FURNACE_FILE].")] = None,
):
    """Serve the REST API; every setting can also come from a BURDEN_* variable (see docs/service.md)."""
    import uvicorn
    from pydantic import ValidationError

    from ..app import create_app
    from ..config import Settings
    from ..logs import configure_logging

    overrides = {k: v for k, v in {"host": host, "port": port, "db": db, "furnace_file": furnace}.items()
                 if v is not None}
    try:
        settings = Settings(**overrides)
        secret = settings.api_key.get_secret_value() if settings.api_key else None
        configure_logging(settings.log_level, secrets=[secret])
        web = create_app(settings)
    except ValidationError as exc:
        problems = "; ".join(f"BURDEN_{'.'.join(map(str, e['loc'])).upper()}: {e['msg']}" for e in exc.errors())
        typer.echo(f"error: bad setting: {problems}", err=True)
        raise typer.Exit(2)
    except BurdenError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    uvicorn.run(web, host=settings.host, port=settings.port, log_config=None, access_log=False,
                timeout_graceful_shutdown=10)
