"""Operations: GET /healthz (liveness), GET /readyz (database, schema, storage faults, replay), GET /metrics."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse
from sqlalchemy.exc import SQLAlchemyError

from ..answers import HealthAnswer, ReadyAnswer
from ..db import FAULT_REASONS, Database, head_revision
from ..errors import ServiceFault
from ..metrics import CONTENT_TYPE
from ..state import ReplayReport

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=HealthAnswer)
async def healthz():
    """Liveness: the process answers."""
    return {"status": "ok"}


@router.get("/readyz", response_model=ReadyAnswer, responses={503: {
    "model": ReadyAnswer, "description": "Database unreachable, schema not at head, or a storage fault."}})
def readyz(request: Request):
    """Readiness: the database answers, its schema is at the revision this code needs, and no
    storage fault is open: one lasts until a dump commits again (the level-2 system retries after
    ``Retry-After``), a damaged file until a restart. ``replay`` says what the last rebuild of the
    state from the log (at start) skipped."""
    db, state, head = request.app.state.db, request.app.state.furnace_state, head_revision()
    try:
        db.ping()
        state.check_files(db)
        revision, database = db.revision(), "ok"
    except (SQLAlchemyError, ServiceFault) as exc:
        revision, database = None, f"error: {type(exc).__name__}"
    fault = fault_answer(db)
    ready = database == "ok" and revision == head and fault is None
    answer = {"status": "ready" if ready else "not_ready", "database": database, "revision": revision,
              "head": head, "dumps_logged": state.view.dumps_logged, "fault": fault,
              "replay": replay_answer(state.replay)}
    return answer if ready else JSONResponse(answer, status_code=503)


def fault_answer(db: Database) -> dict | None:
    fault = db.health.fault
    if fault is None:
        return None
    return {"kind": fault.kind.kind, "reason": FAULT_REASONS[fault.kind].format(fault.error), "since": fault.since}


def replay_answer(report: ReplayReport) -> dict:
    return {"from_seq": report.from_seq, "replayed": report.replayed, "rows_skipped": report.rows_skipped,
            "skipped": [{"seq": seq, "reason": reason} for seq, reason in report.skipped],
            "snapshots_refused": report.snapshots_refused}


@router.get("/metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text format."}})
def metrics(request: Request):
    """Requests, latency, dumps logged, inputs rejected and solver time, for Prometheus."""
    return Response(request.app.state.metrics.render(), media_type=CONTENT_TYPE)
