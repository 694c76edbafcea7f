"""POST /v1/corrections/table: corrected angles per gear across many stock lines, a lookup table."""

from __future__ import annotations

from fastapi import APIRouter, Request

from .. import present
from ..answers import CorrectionTableAnswer
from ..schemas import CorrectionTableRequest
from ..whatif import check_cost, table_cost
from .corrections import charging_matrix
from .deps import JsonRoute, chain_for, refusals

router = APIRouter(tags=["model"], route_class=JsonRoute)


@router.post("/v1/corrections/table", response_model=CorrectionTableAnswer, response_model_exclude_unset=True,
             responses=refusals(413, 422, 503))
async def correction_table(body: CorrectionTableRequest, request: Request):
    """Correct every gear's angle for each of ``stock_lines_m`` (paper Sect. 3.4, Eq. 12), as a table.

    What a level-2 system or a PLC loads as a lookup table: per gear, the corrected angle and the
    status at each stock line, aligned with ``stock_lines_m``. The same numbers as one
    ``POST /v1/corrections`` per stock line, computed at once in the what-if executor (a 503 with
    ``Retry-After`` when it is full).
    """
    chain = chain_for(request, body.scene)
    matrix = charging_matrix(request.app.state.config, body.matrix)
    check_cost(table_cost(chain, matrix, len(body.stock_lines_m)), request.app.state.settings.whatif_max_cost)
    return await request.app.state.whatifs.run(tabulate, body, request, chain, matrix)


def tabulate(body: CorrectionTableRequest, request: Request, chain, matrix) -> CorrectionTableAnswer:
    """The answer to a correction-table request."""
    table = chain.correction_table(body.stock_lines_m, body.reference_stock_line_m, matrix)
    request.app.state.metrics.observe_stages(table.diagnostics)
    return present.correction_table(table)
