"""The dump log: POST /v1/dumps, GET /v1/dumps, GET /v1/dumps/{dump_id} and its plot."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Query, Request, Response

from .. import db as log_db
from ..answers import DumpAnswer, DumpDetail, DumpList
from ..errors import ApiError
from ..schemas import DUMP_ID_PATTERN, DumpRequest
from ..state import not_in_log
from .deps import Db, ReadSession, State, refusals, require_api_key

router = APIRouter(tags=["dumps"])
DumpId = Annotated[str, Path(pattern=DUMP_ID_PATTERN, description="The dump_id the dump was logged with.")]
RETRY_HEADER = "X-Idempotent-Replay"


@router.post("/v1/dumps", status_code=201, response_model=DumpAnswer, response_model_exclude_unset=True,
             dependencies=[Depends(require_api_key)],
             responses={**refusals(401, 409, 413, 422),
                        201: {"description": "Logged (or, for a retry, the answer stored when it was logged; "
                                             f"then `{RETRY_HEADER}: true`)."}})
def post_dump(body: DumpRequest, response: Response, state: State, db: Db):
    """Correct the gears for the measured stock line, lay the batch on the furnace's burden, log it.

    The dump and its answer are committed to the log before the answer is sent. A retry with the
    same ``dump_id`` and body gets the stored answer and logs nothing; the same ``dump_id`` with
    another body gets 409. A gear that cannot be charged at this stock line (stall, buried tip)
    gets 422 naming the physics, and nothing is logged.
    """
    answer, retry = state.record(db, body)
    response.headers[RETRY_HEADER] = "true" if retry else "false"
    return answer


@router.get("/v1/dumps", response_model=DumpList, responses=refusals(422))
def list_dumps(request: Request, session: ReadSession,
               limit: Annotated[int, Query(ge=1, description="Dumps per page (at most BURDEN_MAX_PAGE).")] = 50,
               before: Annotated[int | None, Query(ge=1, description="Only dumps logged before this `seq`.")] = None):
    """The logged dumps, newest first; follow ``next_before`` for older pages."""
    largest = request.app.state.settings.max_page
    if limit > largest:
        raise ApiError(422, "limit", f"must be at most {largest} (BURDEN_MAX_PAGE)", "less_than_equal")
    dumps, next_before = log_db.dump_page(session, limit, before)
    return {"dumps": dumps, "next_before": next_before}


@router.get("/v1/dumps/{dump_id}", response_model=DumpDetail, response_model_exclude_unset=True,
            responses=refusals(404, 422))
def get_dump(dump_id: DumpId, session: ReadSession):
    """The logged request (as validated) and the answer it was given."""
    row = log_db.find_dump(session, dump_id)
    if row is None:
        raise not_in_log(dump_id)
    return {"seq": row.seq, "dump_id": row.dump_id, "logged_at": row.logged_at,
            "request": json.loads(row.request_json), "answer": json.loads(row.answer_json)}


@router.get("/v1/dumps/{dump_id}/plot.png", response_class=Response, responses={
    **refusals(404, 422), 200: {"content": {"image/png": {}}, "description": "The burden profile with the "
                                "trajectories and layers, and the ore/coke ratio beside it."}})
def plot_dump(dump_id: DumpId, state: State, db: Db):
    """The dump drawn again from the log: profile, trajectories, layers and ratio."""
    from ..plots import charge_figure, png_bytes  # matplotlib is loaded only when a plot is asked for

    result = state.replay_for_plot(db, dump_id)
    return Response(png_bytes(charge_figure(result, state.config)), media_type="image/png")
