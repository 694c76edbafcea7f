"""GET /v1/furnace: the furnace configuration in use, in the units of the furnace file."""

from __future__ import annotations

from fastapi import APIRouter, Request

from ..answers import FurnaceAnswer
from .deps import StrictQuery

router = APIRouter(tags=["furnace"], route_class=StrictQuery)


@router.get("/v1/furnace", response_model=FurnaceAnswer)
async def furnace(request: Request):
    """The furnace in use: geometry, chute, feeder, materials, charging matrix, with units in the key names."""
    return request.app.state.furnace_document
