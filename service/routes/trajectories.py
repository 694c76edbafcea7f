"""POST /v1/trajectories: falling points of one material at several chute angles."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter, Request

from .. import present
from ..answers import TrajectoryAnswer
from ..matrix import check_degrees
from ..schemas import TrajectoryRequest
from .deps import JsonRoute, State, chain_for, refusals

router = APIRouter(tags=["model"], route_class=JsonRoute)


@router.post("/v1/trajectories", response_model=TrajectoryAnswer, response_model_exclude_unset=True,
             responses=refusals(413, 422, 503))
async def trajectories(body: TrajectoryRequest, request: Request, state: State):
    """Trajectory of ``material`` at each of ``angles_deg`` down to a flat stock line (paper Table 7).

    With the effect ``landing: surface`` the stream lands on the furnace's current burden
    surface, descended to ``stock_line_m`` as the next dump would find it (a surface already below
    it stays there: warning ``stock_line_shortfall``). Computed in the
    what-if executor (a 503 with ``Retry-After`` when it is full). Angles that are all below
    1.6 deg look like radians and are refused (422), as in a matrix.
    """
    check_degrees(body.angles_deg, "angles_deg")
    chain = chain_for(request, body.scene, ("trajectories",))
    return await request.app.state.whatifs.run(trajectory_answer, body, request, state, chain)


def trajectory_answer(body: TrajectoryRequest, request: Request, state, chain) -> TrajectoryAnswer:
    run = chain.trajectories(body.material, np.radians(body.angles_deg), body.stock_line_m, state.view.bed)
    request.app.state.metrics.observe_stages(run.diagnostics)
    return present.trajectory_answer(run, with_points=body.points)
