"""The dump log: POST /v1/dumps, its void, GET /v1/dumps, GET /v1/dumps/{dump_id} and its plot."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Request, Response, Security
from pydantic_core import to_json

from .. import db as log_db
from .. import present
from ..answers import DumpAnswer, DumpDetail, DumpList, VoidAnswer
from ..errors import ApiError
from ..schemas import DUMP_ID_PATTERN, DumpRequest, VoidRequest
from ..state import FurnaceState, not_in_log
from .deps import Db, KeyedWrite, ReadSession, State, StrictQuery, api_key_header, refusals

writes = APIRouter(tags=["dumps"], route_class=KeyedWrite)
router = APIRouter(tags=["dumps"], route_class=StrictQuery)
DumpId = Annotated[str, Path(pattern=DUMP_ID_PATTERN, description="The dump_id the dump was logged with.")]
RETRY_HEADER = "X-Idempotent-Replay"
REPLAY = {RETRY_HEADER: {"description": "true for a retry answered from the log, false otherwise.",
                         "schema": {"type": "string", "enum": ["true", "false"]}}}


@writes.post("/v1/dumps", status_code=201, response_model=DumpAnswer, response_model_exclude_unset=True,
             dependencies=[Security(api_key_header)],
             responses={**refusals(401, 409, 413, 422, 503),
                        201: {"description": "Logged (or, for a retry, the answer stored when it was logged; "
                                             f"then `{RETRY_HEADER}: true`).", "headers": REPLAY}})
def post_dump(body: DumpRequest, response: Response, state: State, db: Db):
    """Correct the gears for the measured stock line, lay the batch on the furnace's burden, log it.

    The dump and its answer are committed to the log before the answer is sent. A retry with the
    same ``dump_id`` and body gets the stored answer and logs nothing; the same ``dump_id`` with
    another body gets 409. A gear that cannot be charged at this stock line (stall, buried tip)
    gets 422 naming the physics, and nothing is logged. A fault of the log's storage is a 503
    with ``Retry-After``: retry with the same body (a dump that was logged after all is then
    answered from the log).
    """
    answer, retry = state.record(db, body)
    if retry:
        return as_logged(answer, 201, {RETRY_HEADER: "true"})
    response.headers[RETRY_HEADER] = "false"
    return answer


@writes.post("/v1/dumps/{dump_id}/void", status_code=201, response_model=VoidAnswer,
             dependencies=[Security(api_key_header)],
             responses={**refusals(401, 404, 409, 413, 422, 503),
                        201: {"description": "Voided (or, for a retry with the same reason, the void already "
                                             f"logged; then `{RETRY_HEADER}: true`).", "headers": REPLAY}})
def void_dump(dump_id: DumpId, body: VoidRequest, response: Response, state: State, db: Db):
    """Declare a logged dump void: a mistaken dump (a unit slip, a dump logged twice) is taken out
    of the burden state without deleting anything.

    A void record is appended to the log; ``GET /v1/dumps/{dump_id}`` still shows the dump, with
    the void; ``/v1/state`` is rebuilt without it and equals the state of a log that never had it.
    A retry with the same reason logs nothing; another reason gets 409. A void dump is not
    charged again: a dump with its ``dump_id`` gets 409.
    """
    answer, retry = state.void(db, dump_id, body.reason)
    response.headers[RETRY_HEADER] = "true" if retry else "false"
    return answer


@router.get("/v1/dumps", response_model=DumpList, responses=refusals(422, 503))
def list_dumps(request: Request, session: ReadSession,
               limit: Annotated[int, Query(ge=1, description="Dumps per page (at most BURDEN_MAX_PAGE).")] = 50,
               before: Annotated[int | None, Query(ge=1, le=log_db.LARGEST_SEQ,
                                                   description="Only dumps logged before this `seq`.")] = None):
    """The logged dumps, newest first; follow ``next_before`` for older pages."""
    largest = request.app.state.settings.max_page
    if limit > largest:
        raise ApiError(422, "limit", f"must be at most {largest} (BURDEN_MAX_PAGE)", "less_than_equal",
                       loc=["query", "limit"])
    dumps, next_before = log_db.dump_page(session, limit, before)
    return {"dumps": dumps, "next_before": next_before}


@router.get("/v1/dumps/{dump_id}", response_model=DumpDetail, response_model_exclude_unset=True,
            responses=refusals(404, 422, 503))
def get_dump(dump_id: DumpId, session: ReadSession, db: Db):
    """The logged request (as validated, ``measured_at`` in UTC) and the answer it was given, as
    logged: a dump an earlier version logged lacks the keys added to the answers since."""
    row, void = log_db.find_dump_and_void(session, dump_id)
    if row is None:
        raise not_in_log(dump_id)
    return as_logged({"seq": row.seq, "dump_id": row.dump_id, "logged_at": row.logged_at,
                      "request": db.logged_json(row.request_json, dump_id),
                      "answer": db.logged_json(row.answer_json, dump_id),
                      "void": present.logged_void(row, void)})


def as_logged(content: dict, status_code: int = 200, headers: dict[str, str] | None = None) -> Response:
    """JSON of what the log holds, serialised as FastAPI serialises an answer model, but not
    validated by today's models: a dump an earlier version logged lacks keys added since."""
    return Response(to_json(content), status_code, headers, media_type="application/json")


@router.get("/v1/dumps/{dump_id}/plot.png", response_class=Response, responses={
    **refusals(404, 422, 503), 200: {"content": {"image/png": {}}, "description": "The burden profile with the "
                                     "trajectories and layers, and the ore/coke ratio beside it."}})
async def plot_dump(dump_id: DumpId, request: Request, state: State, db: Db):
    """The dump drawn again from the log: profile, trajectories, layers and ratio.

    Drawn in the what-if executor (a 503 with ``Retry-After`` when it is full); the last
    ``BURDEN_PLOTS_KEPT`` plots are kept and sent again without being drawn.
    """
    plots = request.app.state.plots
    png = plots.get(dump_id)
    if png is None:
        png = await request.app.state.whatifs.run(draw, state, db, dump_id)
        plots.put(dump_id, png)
    return Response(png, media_type="image/png")


def draw(state: FurnaceState, db, dump_id: str) -> bytes:
    """The PNG of a dump, replayed from the log."""
    result = state.replay_for_plot(db, dump_id)  # a dump not in the log is a 404 before matplotlib loads
    from ..plots import charge_figure, png_bytes  # matplotlib is loaded only when a plot is drawn

    return png_bytes(charge_figure(result, state.config))
