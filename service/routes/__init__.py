"""One router per resource; :data:`ROUTERS` lists them in the order the docs show them."""

from . import correction_tables, corrections, dumps, furnace, health, state, trajectories, ui

ROUTERS = [trajectories.router, corrections.router, correction_tables.router, dumps.router, state.router,
           furnace.router, health.router, ui.router]
