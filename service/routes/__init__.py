"""One router per resource (the dump log's writes apart, for their key check); :data:`ROUTERS`
lists them in the order the docs show them."""

from . import correction_tables, corrections, dumps, furnace, health, state, trajectories, ui

ROUTERS = [trajectories.router, corrections.router, correction_tables.router, dumps.writes, dumps.router,
           state.router, furnace.router, health.router, ui.router]
