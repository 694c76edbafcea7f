"""GET /v1/state: the furnace's current burden surface and layers."""

from __future__ import annotations

from fastapi import APIRouter

from ..answers import StateAnswer
from .deps import State, StrictQuery

router = APIRouter(tags=["state"], route_class=StrictQuery)


@router.get("/v1/state", response_model=StateAnswer)
def current_state(state: State):
    """The burden surface and layers after the last logged dump (rebuilt from the log at start)."""
    return state.describe()
