"""POST /v1/corrections: corrected chute angles for a measured stock line, and what else the scene asks."""

from __future__ import annotations

from fastapi import APIRouter, Request

from burden.model.correction import TARGETS

from .. import present
from ..answers import CorrectionAnswer
from ..matrix import to_gears
from ..schemas import CorrectionRequest, Matrix
from ..whatif import check_cost, correction_cost
from .deps import JsonRoute, chain_for, refusals

router = APIRouter(tags=["model"], route_class=JsonRoute)


def charging_matrix(config, matrix: Matrix):
    """The furnace file's matrix with the request's materials replacing its gears (as ``burden correct``)."""
    return config.matrix.with_gears({m: to_gears(rows, f"matrix.{m}") for m, rows in matrix.rows().items()})


INLINE_STAGES = frozenset({"correction", "trajectories"})
"""Stages cheap enough to run on the event loop: without the Coriolis ODE they take about 1 ms,
less than the hops to and from a thread cost on a 2-core machine (about 1.5 ms, measured:
docs/service.md), with a closed-form correction target. Heavier scenes (``ratio_profile`` lays
about a hundred charges) go to the what-if executor."""


@router.post("/v1/corrections", response_model=CorrectionAnswer, response_model_exclude_unset=True,
             responses=refusals(413, 422, 503))
async def corrections(body: CorrectionRequest, request: Request):
    """Correct every gear's angle for ``stock_line_m`` (paper Sect. 3.4, Eq. 12).

    ``scene.outputs`` decides what else is computed, and nothing more runs: ``trajectories``
    (the path of each gear's stream), ``profile``, ``ratio_profile`` and ``layers`` (a what-if
    charge of the whole matrix on a fresh bed after warm-up charges; the furnace's state is not
    touched). A gear that cannot be charged (stall, buried tip) has its status and null angles.
    A what-if whose estimated cost is over ``BURDEN_WHATIF_MAX_COST`` is a 422 ``too_costly``;
    with every what-if worker busy and the queue full, a 503 with ``Retry-After``.
    """
    chain = chain_for(request, body.scene, tuple(body.scene.outputs))
    matrix = charging_matrix(request.app.state.config, body.matrix)
    check_cost(correction_cost(chain, matrix), request.app.state.settings.whatif_max_cost)
    if INLINE_STAGES.issuperset(chain.scene.stages) and not chain.scene.effects.coriolis \
            and chain.correction in TARGETS:
        return correct(body, request, chain, matrix)
    return await request.app.state.whatifs.run(correct, body, request, chain, matrix)


def correct(body: CorrectionRequest, request: Request, chain, matrix) -> CorrectionAnswer:
    """The answer to a corrections request."""
    result = chain.run(body.stock_line_m, body.reference_stock_line_m, matrix)
    request.app.state.metrics.observe_stages(result.diagnostics)
    return present.correction_answer(result, chain.scene.outputs)
