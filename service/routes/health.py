"""Operations: GET /healthz (liveness), GET /readyz (database and schema), GET /metrics (Prometheus)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse
from sqlalchemy.exc import SQLAlchemyError

from ..answers import HealthAnswer, ReadyAnswer
from ..db import head_revision
from ..metrics import CONTENT_TYPE

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=HealthAnswer)
async def healthz():
    """Liveness: the process answers."""
    return {"status": "ok"}


@router.get("/readyz", response_model=ReadyAnswer,
            responses={503: {"model": ReadyAnswer, "description": "Database unreachable or schema not at head."}})
def readyz(request: Request):
    """Readiness: the database answers and its schema is at the revision this code needs."""
    db, head = request.app.state.db, head_revision()
    try:
        db.ping()
        revision, database = db.revision(), "ok"
    except SQLAlchemyError as exc:
        revision, database = None, f"error: {type(exc).__name__}"
    ready = database == "ok" and revision == head
    answer = {"status": "ready" if ready else "not_ready", "database": database, "revision": revision,
              "head": head, "dumps_logged": request.app.state.furnace_state.view.dumps_logged}
    return answer if ready else JSONResponse(answer, status_code=503)


@router.get("/metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text format."}})
def metrics(request: Request):
    """Requests, latency, dumps logged, inputs rejected and solver time, for Prometheus."""
    return Response(request.app.state.metrics.render(), media_type=CONTENT_TYPE)
