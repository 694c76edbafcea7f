"""GET /ui: the operator page, rendered on the server from the dump log; read-only, no API key.

It shows the furnace in use and the service's readiness; the latest dump charged with each gear's
nominal and corrected angle, falling point and warnings; that dump's picture
(``/v1/dumps/{id}/plot.png``: the profile, the layers and the ore/coke ratio); the stock line and
the corrected angles of the last dumps. ``static/ui.js`` fetches ``GET /ui/live`` (the same page
without its frame) every :data:`REFRESH_S` seconds and swaps it in; it asks for the picture again
only when the latest dump changes, since a plot costs a second or two of CPU. Every asset is
served from the package (``/ui/static/...``): nothing is loaded from another host.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from importlib import resources

from fastapi import APIRouter, Request, Response
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.templating import Jinja2Templates

from .. import db as log_db
from .. import present
from ..errors import ApiError
from ..ui_chart import GEAR_COLOURS, Chart, Series, line_chart
from . import health
from .deps import Db, ReadSession

PACKAGE = resources.files("burden.service")
TEMPLATES = Jinja2Templates(directory=str(PACKAGE / "templates"))
ASSETS = {"ui.css": "text/css", "ui.js": "text/javascript", "favicon.svg": "image/svg+xml"}
RECENT_DUMPS = 24
"""Dumps in the table and the charts."""
REFRESH_S = 5

router = APIRouter(include_in_schema=False)


@router.get("/ui", response_class=HTMLResponse)
def operator_page(request: Request, session: ReadSession, db: Db):
    """The whole page."""
    return TEMPLATES.TemplateResponse(request, "ui.html", operator_view(request, session, db))


@router.get("/ui/live", response_class=HTMLResponse)
def live_view(request: Request, session: ReadSession, db: Db):
    """The part of the page that refreshes, as HTML."""
    return TEMPLATES.TemplateResponse(request, "ui_live.html", operator_view(request, session, db))


@router.get("/ui/static/{name}")
async def asset(name: str):
    """A file of the page (its style, its script, its icon)."""
    if name not in ASSETS:
        raise ApiError(404, "name", f"no asset {name!r}", "not_found")
    return FileResponse(str(PACKAGE / "static" / name), media_type=ASSETS[name],
                        headers={"Cache-Control": "no-cache"})


def operator_view(request: Request, session, db) -> dict:
    """What the templates show, read from the log (answers as logged, so keys added later show too).

    The latest dump is the last one charged, whose bed ``/v1/state`` holds; void dumps are listed,
    marked, and left out of the charts. An answer that does not parse is the log's damage:
    :class:`~burden.service.errors.LogCorrupt` (a 503), as for ``GET /v1/dumps/{id}``."""
    summaries, _ = log_db.dump_page(session, RECENT_DUMPS, None)
    recent = [logged_dump(session, db, s["dump_id"]) for s in summaries]
    last = log_db.log_extent(session).last_charged
    return {"furnace": request.app.state.furnace_document, "ready": readiness(request),
            "latest": None if last is None else db.logged_json(last.answer_json, last.dump_id), "recent": recent,
            "charts": history_charts([a for a in reversed(recent) if a["void"] is None]),
            "refresh_s": REFRESH_S, "rendered_at": datetime.now(UTC).strftime("%H:%M:%S UTC"),
            "gear_notes": gear_notes}


def logged_dump(session, db, dump_id: str) -> dict:
    """A dump's answer as logged, with ``void``: its void record, or None."""
    row, void = log_db.find_dump_and_void(session, dump_id)
    return {**db.logged_json(row.answer_json, dump_id),
            "void": present.logged_void(row, void)}


def readiness(request: Request) -> dict:
    """``GET /readyz``'s answer, whether ready (a dict) or not (a 503 response)."""
    answer = health.readyz(request)
    return json.loads(answer.body) if isinstance(answer, Response) else answer


GEAR_NOTES = {"wall_collision": "wall collision", "attenuation_extrapolated": "k extrapolated beyond its fit",
              "at_tilt_limit": "held at the tilt limit"}
"""How the page says each warning kind of a gear."""


def gear_notes(gear: dict) -> list[str]:
    """What an operator should know of a gear: a status other than ok, and each of its warnings."""
    notes = [] if gear["status"] == "ok" else [gear["status"].replace("_", " ")]
    for kind in gear.get("warnings", []):
        if kind == gear["status"]:
            continue
        depth = gear.get("collision_depth_m") if kind == "wall_collision" else None
        notes.append(GEAR_NOTES.get(kind, kind.replace("_", " ")) + (f" at {depth:.2f} m" if depth is not None else ""))
    return notes


def warning_text(warning) -> str:
    """An answer's warning as a line of text: its sentence (``message``)."""
    return warning["message"] if isinstance(warning, dict) else str(warning)


TEMPLATES.env.filters["warning_text"] = warning_text


UTC_FORMS = {"stamp": "%Y-%m-%d %H:%M:%S UTC", "minute": "%Y-%m-%d %H:%M", "clock": "%H:%M"}
"""How the page writes a time: whole, to the minute (a table's column says UTC), or the clock alone."""


def utc_stamp(stamp: str, form: str = "stamp") -> str:
    """An ISO 8601 time with an offset in UTC, as :data:`UTC_FORMS` names (``2026-12-12 08:04:00 UTC``):
    the page's times are all in UTC, whatever offset a dump's ``measured_at`` was sent with."""
    return datetime.fromisoformat(stamp).astimezone(UTC).strftime(UTC_FORMS[form])


TEMPLATES.env.filters["utc_stamp"] = utc_stamp


def history_charts(logged: list[dict]) -> list[Chart]:
    """The stock line, and the corrected angle of each gear, of ``logged`` (oldest first), against the
    time each was measured (or logged) in UTC."""
    if not logged:
        return []
    labels = [utc_stamp(a["measured_at"] or a["logged_at"], "clock") for a in logged]
    stock_line = Series("stock line [m]", "stock-line", list(enumerate(a["stock_line_m"] for a in logged)),
                        markers=True)
    numbers = sorted({g["gear"] for a in logged for g in a["gears"]}, reverse=True)
    series = []
    for material in dict.fromkeys(a["material"] for a in logged):
        for number in numbers:
            points = [(i, g["corrected_angle_deg"]) for i, a in enumerate(logged) if a["material"] == material
                      for g in a["gears"] if g["gear"] == number]
            if points:
                css = f"{material} gear-{numbers.index(number) % GEAR_COLOURS}"
                series.append(Series(f"{material} {number}", css, points, True))
    return [line_chart("stock line [m]", [stock_line], labels, height=150, downward=True),
            line_chart("corrected chute angle [deg]", series, labels, height=230)]
