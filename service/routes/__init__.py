"""One router per resource; :data:`ROUTERS` lists them in the order the docs show them."""

from . import corrections, dumps, furnace, health, state, trajectories, ui

ROUTERS = [trajectories.router, corrections.router, dumps.router, state.router, furnace.router, health.router, ui.router]
