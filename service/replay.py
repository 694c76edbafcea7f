"""Replaying recorded stock-line traces against a running ``burden serve``, as a plant's rig does.

A trace is a CSV file, one row per dump (see docs/deploy.md). :func:`read_trace` reads it and
marks the rows that cannot even be sent; :func:`replay` posts the others to ``POST /v1/dumps`` in
order, checks every answer with :func:`check_answer` and collects a :class:`Report`: what was
accepted, every error by kind (an expected refusal apart from a failure), latencies and the
corrected angle of every gear.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime
from pathlib import Path

import httpx
import numpy as np

from burden.model import default_furnace
from burden.model.errors import BurdenError, InvalidInput, shown, shown_name

from . import present
from .matrix import parse_notation, to_rows
from .paths import input_problem

REQUEST_COLUMNS = ("dump_id", "material", "stock_line_m", "batch_mass_kg")
TIME_COLUMNS = ("time_s", "time")
OPTIONAL_COLUMNS = ("matrix", "expect")
OTHER_SEPARATORS = {";": "semicolons", "\t": "tabs"}
"""Separators a spreadsheet may save a "CSV" with (by its locale) instead of the comma."""
ACCEPTED, MISSING_VALUE, UNPARSEABLE = "accepted", "client:missing_value", "client:unparseable"
INVALID_ANSWER, UNCLEAR_REFUSAL, TRANSPORT = "invalid_answer", "unclear_refusal", "transport"
PERCENTILES = (50, 95, 99)
STOCK_LINE_BIN_M = 0.1
LARGEST_TIME_S = 1e10
"""A ``time_s`` beyond this many seconds (about 317 years) from zero, or not finite, is a row that
cannot be sent (``client:unparseable``) and has no time: the replay's clock runs on through every
later row and trace, and would be lost in it."""
LONGEST_PACED_S = 366 * 86_400.0
"""The longest a replay paced by ``--speed`` may last [s]: a year. Longer is a slip (0.01 for 100), and
past about 292 years no clock can even wait for the last row."""


@dataclass(frozen=True)
class TraceRow:
    """One dump of a trace, as read.

    Attributes
    ----------
    trace : str
        The trace's file name.
    line : int
        Line number in the file (the header is line 1).
    time_s : float or None [s]
        Since the trace's first timed row; ``None`` when the row has no time.
    measured_at : str or None
        The row's ISO 8601 time, sent as ``measured_at``.
    stock_line_m : float or None [m]
        As the stock rods read it; NaN and infinities are kept and sent.
    matrix : list of dict or None
        ``[{gear, angle_deg, rings}]`` overriding the furnace's matrix for this dump.
    expect : str
        ``ok``, ``client`` (the row cannot be sent) or an HTTP status such as ``422``.
    problem : tuple of (kind, reason) or None
        Why the row cannot be sent.
    """

    trace: str
    line: int
    time_s: float | None
    measured_at: str | None
    dump_id: str
    material: str
    stock_line_m: float | None
    batch_mass_kg: float | None
    matrix: list[dict] | None
    expect: str
    problem: tuple[str, str] | None


@dataclass(frozen=True)
class Trace:
    name: str
    rows: tuple[TraceRow, ...]


@dataclass
class Outcome:
    """What became of one row: ``kind`` is ``accepted`` or the kind of error."""

    trace: str
    line: int
    dump_id: str
    material: str
    stock_line_m: float | None
    clock_s: float | None
    expect: str
    kind: str
    expected: bool
    reason: str = ""
    status_code: int | None = None
    latency_s: float | None = None
    gears: list[dict] = field(default_factory=list)


def read_trace(path, gears: Sequence[int] | None = None) -> Trace:
    """Read a trace CSV; a malformed header raises :class:`InvalidInput`, a malformed row does not.

    ``gears`` (outermost first) number the gears of a ``matrix`` written without them: the furnace's
    own, the default furnace's when omitted. Lines starting with ``#`` are comments. A row with a
    missing or unparseable value comes back with its ``problem`` set, so that the replay can report
    it and go on.
    """
    path = Path(path)
    gears = default_furnace().gears if gears is None else gears
    named = shown_name(path)  # as each error names the trace
    problem = input_problem(path, "the trace")
    if problem is not None:
        raise InvalidInput(named, problem)
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()  # a spreadsheet's BOM or not
    except OSError as exc:
        raise InvalidInput(named, f"cannot read the trace: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise InvalidInput(named, f"not UTF-8 text ({exc.reason} at byte {exc.start}); save the trace as "
                                  "UTF-8 CSV") from None
    numbered = [(n, text) for n, text in enumerate(lines, 1) if text.strip() and not text.startswith("#")]
    if not numbered:
        raise InvalidInput(named, "the trace is empty")
    reader = csv.DictReader(text for _, text in numbered)
    try:
        _check_columns(named, reader.fieldnames or [])
        rows = [_row(path.name, numbered[i + 1][0], record, gears) for i, record in enumerate(reader)]
    except csv.Error as exc:  # a field over csv.field_size_limit(), a stray NUL
        raise InvalidInput(f"{named}:{numbered[min(reader.line_num, len(numbered) - 1)][0]}",
                           f"not a CSV row: {exc}") from None
    if not rows:
        raise InvalidInput(named, "the trace has a header but no rows")
    start = next((r.time_s for r in rows if r.time_s is not None), 0.0)
    return Trace(path.name, tuple(_since(r, start) for r in rows))


def _check_columns(named: str, columns: Sequence[str]):
    held = next((name for mark, name in OTHER_SEPARATORS.items() if len(columns) == 1 and mark in columns[0]), None)
    if held:
        raise InvalidInput(named, f"the header is one column that holds {held}: save the trace as CSV with commas "
                                  "between the columns (and a point as the decimal mark)")
    missing = [c for c in REQUEST_COLUMNS if c not in columns]
    times = [c for c in TIME_COLUMNS if c in columns]
    unknown = [c for c in columns if c not in REQUEST_COLUMNS + TIME_COLUMNS + OPTIONAL_COLUMNS]
    repeated = [c for c in dict.fromkeys(columns) if columns.count(c) > 1]  # csv would keep the last one's values
    if missing or len(times) != 1 or unknown or repeated:
        raise InvalidInput(named, f"needs one time column ({' or '.join(TIME_COLUMNS)}), the columns "
                                  f"{', '.join(REQUEST_COLUMNS)}, and may have {', '.join(OPTIONAL_COLUMNS)}, "
                                  f"each once; time columns: {', '.join(times) or 'none'}, "
                                  f"missing: {', '.join(missing) or 'none'}, "
                                  f"unknown: {', '.join(unknown) or 'none'}, "
                                  f"repeated: {', '.join(repeated) or 'none'}")


def _row(trace: str, line: int, record: Mapping[str, str], gears: Sequence[int]) -> TraceRow:
    text = {k: (v or "").strip() for k, v in record.items() if k is not None}
    expect = text.get("expect") or "ok"
    if not (expect in ("ok", "client") or re.fullmatch("4[0-9][0-9]", expect)):
        raise InvalidInput(f"{trace}:{line}.expect", f"must be ok, client or a 4xx status, got {shown(expect)}")
    problems = [(MISSING_VALUE, f"{name}: missing") for name in REQUEST_COLUMNS if not text[name]]
    if None in record:
        problems.insert(0, (UNPARSEABLE, f"more values than the header has columns: {shown(record[None])}"))
    values = {}
    for name in ("stock_line_m", "batch_mass_kg", "time_s"):
        values[name] = _number(text.get(name, ""), name, problems)
    if values["time_s"] is not None and not abs(values["time_s"]) <= LARGEST_TIME_S:  # NaN fails too
        reason = (f"time_s: must be a finite number of seconds within +-{LARGEST_TIME_S:.0e}, "
                  f"got {shown(text['time_s'])}")
        problems.append((UNPARSEABLE, reason))
        values["time_s"] = None
    measured_at, clock = _iso_time(text.get("time", ""), problems)
    matrix = _matrix(text.get("matrix", ""), gears, problems)
    return TraceRow(trace, line, values["time_s"] if "time_s" in text else clock, measured_at or None,
                    text["dump_id"], text["material"], values["stock_line_m"], values["batch_mass_kg"],
                    matrix, expect, problems[0] if problems else None)


def _number(value: str, name: str, problems: list) -> float | None:
    if not value:
        return None
    try:
        return float(value)
    except ValueError:
        problems.append((UNPARSEABLE, f"{name}: not a number: {shown(value)}"))
        return None


def _iso_time(value: str, problems: list) -> tuple[str, float | None]:
    if not value:
        return "", None
    try:
        moment = datetime.fromisoformat(value)
    except ValueError:
        problems.append((UNPARSEABLE, f"time: not an ISO 8601 time: {shown(value)}"))
        return "", None
    if moment.tzinfo is None:
        problems.append((UNPARSEABLE,
                         f"time: needs a UTC offset (Z or +01:00), as the service requires: {shown(value)}"))
        return "", None
    return value, moment.timestamp()


def _matrix(value: str, gears: Sequence[int], problems: list) -> list[dict] | None:
    if not value:
        return None
    try:
        return to_rows(parse_notation(value, "matrix", gears))
    except BurdenError as exc:
        problems.append((UNPARSEABLE, str(exc)))
        return None


def _since(row: TraceRow, start: float) -> TraceRow:
    if row.time_s is None:
        return row
    return replace(row, time_s=row.time_s - start)


def _span(trace: Trace) -> float:
    """The seconds from a trace's first timed row to its latest [s]."""
    return max((r.time_s for r in trace.rows if r.time_s is not None), default=0.0)


def furnace_matrices(config) -> dict[str, list[dict]]:
    """The request matrix per material of a :class:`model.FurnaceConfig`."""
    return {m: to_rows(gears) for m, gears in config.matrix.gears.items()}


def service_furnace(client: httpx.Client) -> tuple[dict[str, list[dict]], tuple[int, ...]]:
    """The request matrix per material and the gears (outermost first) of the furnace the service
    uses, from one ``GET /v1/furnace``."""
    try:
        response = client.get("/v1/furnace")
        response.raise_for_status()
        furnace = response.json()
        charging = furnace["charging"]
        matrices = {m: [{k: g[k] for k in ("gear", "angle_deg", "rings")} for g in charging["gears"][m]]
                    for m in charging["sequence"]}
        return matrices, tuple(furnace["chute"]["gears"])
    except (httpx.HTTPError, ValueError, KeyError, TypeError) as exc:
        raise InvalidInput("--url", f"cannot read the furnace's matrices and gears from {client.base_url}: "
                                    f"{exc}") from None


def service_matrices(client: httpx.Client) -> dict[str, list[dict]]:
    """The request matrix per material of the furnace the service uses (:func:`service_furnace`)."""
    return service_furnace(client)[0]


def dump_body(row: TraceRow, matrices: Mapping[str, list[dict]]) -> dict:
    """The ``POST /v1/dumps`` body of a row; the furnace's matrix unless the row overrides it."""
    body = {"dump_id": row.dump_id, "material": row.material, "stock_line_m": row.stock_line_m,
            "batch_mass_kg": row.batch_mass_kg,
            "matrix": row.matrix if row.matrix is not None else matrices.get(row.material, [])}
    if row.measured_at:
        body["measured_at"] = row.measured_at
    return body


def check_answer(row: TraceRow, body: Mapping, status_code: int, answer) -> tuple[str, str, list[dict]]:
    """Judge one answer: ``(kind, reason, gears)``.

    A 2xx answer must be to a body of finite numbers (a NaN or infinite stock line must be refused),
    hold only finite numbers and a finite corrected angle for every gear that was sent; a 4xx answer
    must say why. ``kind`` is ``accepted``, ``http_<status>``, ``invalid_answer`` or ``unclear_refusal``.
    """
    if not 200 <= status_code < 300:
        reason = refusal_reason(answer)
        if 400 <= status_code < 500 and not reason:
            return UNCLEAR_REFUSAL, f"HTTP {status_code} without a reason", []
        return f"http_{status_code}", reason, []
    sent_bad = non_finite_paths(dict(body))
    if sent_bad:
        return INVALID_ANSWER, f"HTTP {status_code} to non-finite numbers at {', '.join(sent_bad[:3])}", []
    bad = non_finite_paths(answer)
    if bad:
        return INVALID_ANSWER, f"non-finite numbers at {', '.join(bad[:3])}", []
    gears = answer.get("gears") if isinstance(answer, dict) else None
    if not isinstance(gears, list):
        return INVALID_ANSWER, "no gears in the answer", []
    mine = {g.get("gear"): g for g in gears if isinstance(g, dict) and g.get("material", row.material) == row.material}
    sent = [g["gear"] for g in body["matrix"]]
    missing = [n for n in sent if not isinstance((mine.get(n) or {}).get("corrected_angle_deg"), (int, float))]
    if missing or set(mine) != set(sent):
        return INVALID_ANSWER, f"gears sent {sent}, answered {sorted(mine)}, without a corrected angle {missing}", []
    return ACCEPTED, "", [{"gear": n, "angle_deg": next(g["angle_deg"] for g in body["matrix"] if g["gear"] == n),
                           "corrected_angle_deg": mine[n]["corrected_angle_deg"], "status": mine[n].get("status")}
                          for n in sent]


TEXT_REASON_CHARS = 300
"""A plain-text answer is kept to this many characters in a row's reason."""


def text_answer(response: httpx.Response) -> str:
    """An answer that is no JSON, as one line: an HTML page (a proxy's or another server's, never the
    service's) by its title and the likely cause, plain text as it is, cut at :data:`TEXT_REASON_CHARS`."""
    if "html" in response.headers.get("content-type", ""):
        title = re.search(r"<title[^>]*>(.*?)</title>", response.text, re.IGNORECASE | re.DOTALL)
        name = " ".join(title.group(1).split()) if title else "untitled"
        return f"an HTML page ({name[:80]!r}) instead of the service's JSON: is --url the burden service?"
    return " ".join(response.text.split())[:TEXT_REASON_CHARS]


def refusal_reason(answer) -> str:
    """The reason an error answer gives, as one line (FastAPI's ``detail`` or the whole body)."""
    if isinstance(answer, dict) and "detail" in answer:
        answer = answer["detail"]
    if isinstance(answer, str):
        return answer.strip()
    if isinstance(answer, list):
        return "; ".join(refusal_reason(item) for item in answer)
    if isinstance(answer, dict):
        where = answer.get("field") or answer.get("loc")
        why = answer.get("msg") or answer.get("reason") or answer.get("message")
        if why:
            where = ".".join(map(str, where)) if isinstance(where, list) else where
            return f"{where}: {why}" if where else str(why)
        return json.dumps(answer, sort_keys=True) if answer else ""
    return ""


def non_finite_paths(value, path: str = "$") -> list[str]:
    """JSON paths of every NaN or infinity in a parsed answer."""
    if isinstance(value, float):
        return [] if math.isfinite(value) else [path]
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in non_finite_paths(v, f"{path}.{k}")]
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in non_finite_paths(v, f"{path}[{i}]")]
    return []


def is_expected(expect: str, kind: str) -> bool:
    if expect == "ok":
        return kind == ACCEPTED
    if expect == "client":
        return kind.startswith("client:")
    return kind == f"http_{expect}"


class Replayer:
    """Posts trace rows to a running service over an ``httpx.Client`` whose ``base_url`` is set.

    Parameters
    ----------
    client : httpx.Client
        Any client with the service's base URL, e.g. ``httpx.Client(base_url=url)`` or
        FastAPI's ``TestClient(app)``.
    matrices : mapping of material to list of dict
        The furnace's matrices, for rows without an override.
    speed : float
        How many times faster than recorded the trace is played; 0 plays as fast as possible.
    api_key : str, optional
        Sent as ``X-API-Key``.
    """

    def __init__(self, client: httpx.Client, matrices: Mapping[str, list[dict]], speed: float = 0.0,
                 api_key: str | None = None):
        if not (math.isfinite(speed) and speed >= 0):
            raise InvalidInput("--speed", "must be a finite number >= 0")
        self.client, self.matrices, self.speed = client, matrices, speed
        self.headers = {"Content-Type": "application/json", **({"X-API-Key": api_key} if api_key else {})}

    def play(self, traces: Sequence[Trace], progress: Callable[[int], None] = lambda n: None) -> Report:
        """Every row of every trace, in order; each trace starts where the previous one ended. A pace that
        would last longer than :data:`LONGEST_PACED_S` is refused before anything is sent."""
        recorded = sum(map(_span, traces))
        if self.speed > 0 and not recorded / self.speed <= LONGEST_PACED_S:
            raise InvalidInput("--speed", f"the traces span {recorded:,.6g} s: {self.speed:g} times faster "
                                          f"takes {recorded / self.speed:,.3g} s, more than a year "
                                          f"({LONGEST_PACED_S:,.0f} s); --speed is how many times faster than "
                                          "recorded (60: an hour a minute), 0 as fast as possible")
        outcomes, offset = [], 0.0
        for trace in traces:
            started = time.monotonic()
            for row in trace.rows:
                clock = None if row.time_s is None else offset + row.time_s
                if row.time_s is not None and self.speed > 0:
                    time.sleep(max(0.0, started + row.time_s / self.speed - time.monotonic()))
                outcomes.append(self.send(row, clock))
                progress(1)
            offset += _span(trace)
        return Report([t.name for t in traces], outcomes)

    def send(self, row: TraceRow, clock: float | None = None) -> Outcome:
        """Post one row and judge the answer; a row that cannot be sent is judged as it is."""
        common = {"trace": row.trace, "line": row.line, "dump_id": row.dump_id, "material": row.material,
                  "stock_line_m": row.stock_line_m, "clock_s": clock, "expect": row.expect}
        if row.problem:
            kind, reason = row.problem
            return Outcome(**common, kind=kind, expected=is_expected(row.expect, kind), reason=reason)
        body = dump_body(row, self.matrices)
        # allow_nan: a stock rod's NaN goes out as the JSON the level-2 side would send.
        content = json.dumps(body, allow_nan=True)
        started = time.perf_counter()
        try:
            response = self.client.post("/v1/dumps", content=content, headers=self.headers)
        except httpx.TransportError as exc:
            return Outcome(**common, kind=TRANSPORT, expected=False, reason=f"{type(exc).__name__}: {exc}")
        latency = time.perf_counter() - started
        try:
            answer = response.json()
        except ValueError:
            answer = text_answer(response)
        kind, reason, gears = check_answer(row, body, response.status_code, answer)
        return Outcome(**common, kind=kind, expected=is_expected(row.expect, kind), reason=reason,
                       status_code=response.status_code, latency_s=latency, gears=gears)


@dataclass
class Report:
    """The outcome of every row of a replay, and what they add up to."""

    traces: list[str]
    outcomes: list[Outcome]

    @property
    def ok(self) -> bool:
        """Every row came out as its trace expected."""
        return all(o.expected for o in self.outcomes)

    @property
    def accepted(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.kind == ACCEPTED]

    def errors_by_kind(self) -> dict[str, dict[str, int]]:
        counts = defaultdict(lambda: {"expected": 0, "unexpected": 0})
        for o in self.outcomes:
            if o.kind != ACCEPTED:
                counts[o.kind]["expected" if o.expected else "unexpected"] += 1
        return dict(sorted(counts.items()))

    def latency_ms(self) -> dict[str, float | int | None]:
        """Percentiles of the answer times of every row sent [ms]."""
        times = np.array([o.latency_s for o in self.outcomes if o.latency_s is not None]) * 1000.0
        values = np.percentile(times, PERCENTILES) if times.size else [None] * len(PERCENTILES)
        return {"requests": int(times.size),
                **{f"p{p}": None if v is None else float(v) for p, v in zip(PERCENTILES, values)}}

    def angles_by_stock_line(self) -> list[dict]:
        """Mean corrected angle per gear in 0.1 m stock-line bins, per material and nominal matrix."""
        groups = defaultdict(lambda: defaultdict(list))
        for o in self.accepted:
            nominal = tuple((g["gear"], g["angle_deg"]) for g in o.gears)
            groups[(o.material, nominal)][round(o.stock_line_m / STOCK_LINE_BIN_M) * STOCK_LINE_BIN_M].append(o)
        tables = []
        for (material, nominal), bins in sorted(groups.items()):
            rows = [{"stock_line_m": round(line, 3), "dumps": len(dumps),
                     "corrected_angle_deg": {str(gear): float(np.mean([d.gears[i]["corrected_angle_deg"]
                                                                       for d in dumps]))
                                             for i, (gear, _) in enumerate(nominal)}}
                    for line, dumps in sorted(bins.items())]
            tables.append({"material": material, "nominal_angle_deg": {str(g): a for g, a in nominal}, "bins": rows})
        return tables

    def to_dict(self) -> dict:
        """The report as JSON-ready data (``--report``)."""
        return {
            "ok": self.ok,
            "traces": self.traces,
            "rows": len(self.outcomes),
            "accepted": len(self.accepted),
            "errors": self.errors_by_kind(),
            "latency_ms": self.latency_ms(),
            "angles_by_stock_line": self.angles_by_stock_line(),
            # A trace's NaN or infinite stock line becomes null: the report is strict JSON.
            "outcomes": [{**asdict(o), "stock_line_m": present.finite(o.stock_line_m)} for o in self.outcomes],
        }


__all__ = ["Outcome", "Replayer", "Report", "Trace", "TraceRow", "check_answer", "dump_body", "furnace_matrices",
           "non_finite_paths", "read_trace", "refusal_reason", "service_furnace", "service_matrices"]
