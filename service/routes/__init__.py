"""One router per resource (the dump log's writes apart, for their key check); :data:`ROUTERS`
lists them in the order the docs show them."""

from . import corrections, dumps, furnace, health, state, trajectories

ROUTERS = [trajectories.router, corrections.router, dumps.writes, dumps.router, state.router, furnace.router,
           health.router]
