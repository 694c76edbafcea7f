"""Prometheus metrics of one app: requests, latency, dumps logged, inputs rejected, solver time.

Each app has its own registry, so that tests can build several apps in one process.
"""

from __future__ import annotations

import math

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

HTTP_METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS"})
"""Methods with a label of their own; any other is counted as ``OTHER`` (a client can send any
token as a method, and each label value is a new series)."""
LATENCY_BUCKETS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
CONTENT_TYPE = CONTENT_TYPE_LATEST


class Metrics:
    def __init__(self):
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter("burden_http_requests", "HTTP requests answered.", ["method", "route", "status"],
                                registry=r)
        self.latency = Histogram("burden_http_request_duration_seconds", "Time to answer a request.",
                                 ["method", "route"], buckets=LATENCY_BUCKETS, registry=r)
        self.dumps = Counter("burden_dumps_logged", "Dumps committed to the log.", ["material"], registry=r)
        self.retries = Counter("burden_dump_retries", "Dump retries answered from the log.", registry=r)
        self.rejected = Counter("burden_inputs_rejected", "Input errors refused, by route and reason (a request "
                                "refused for five fields counts five).", ["route", "reason"], registry=r)
        self.solver = Histogram("burden_solver_seconds", "Time in each stage of the model.", ["stage"],
                                buckets=LATENCY_BUCKETS, registry=r)
        self.replayed = Gauge("burden_state_replayed_dumps", "Dumps replayed to rebuild the state at start.",
                              registry=r)
        self.replay_failures = Gauge("burden_state_replay_failures",
                                     "Logged dumps the model refused while rebuilding the state.", registry=r)
        self.dumps_in_log = Gauge("burden_dumps_in_log", "Dumps in the log.", registry=r)
        self.whatifs_admitted = Gauge("burden_whatifs_admitted", "What-ifs running or waiting for a worker.",
                                      registry=r)
        self.faults = Counter("burden_service_faults", "Requests answered 503 for a fault of the service.", ["kind"],
                              registry=r)
        self.dumps_voided = Gauge("burden_dumps_voided", "Dumps declared void in the log.", registry=r)
        self.latest_stock_line = Gauge("burden_latest_stock_line_m", "Stock line of the latest dump this process "
                                       "answered (NaN before its first).", registry=r)
        self.latest_angle = Gauge("burden_latest_corrected_angle_deg", "Corrected chute angle of each gear of "
                                  "the latest dump of each material this process answered (NaN where the gear has "
                                  "none).", ["material", "gear"], registry=r)
        self.at_tilt_limit = Gauge("burden_latest_gears_at_tilt_limit", "Gears of the latest dump this process "
                                   "answered held at the chute's tilt limit (NaN before its first).", registry=r)
        for before_any_dump in (self.latest_stock_line, self.at_tilt_limit):  # 0 would read as a dump at 0 m
            before_any_dump.set(math.nan)
        self.warnings = Counter("burden_dump_warnings", "Warnings given in dump answers.", ["kind"], registry=r)
        self._gears: dict[str, set[str]] = {}

    def observe_request(self, method: str, route: str, status: int, seconds: float):
        method = method if method in HTTP_METHODS else "OTHER"
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(method, route).observe(seconds)

    def observe_stages(self, diagnostics):
        for stage in diagnostics.stages:
            self.solver.labels(stage.name).observe(stage.seconds)

    def observe_dump(self, stock_line: float, answer):
        """The process gauges of a dump answer (:class:`burden.service.answers.DumpAnswer`)."""
        self.latest_stock_line.set(stock_line)
        gears = {str(g.gear): g.corrected_angle_deg for g in answer.gears}
        for stale in self._gears.get(answer.material, set()) - set(gears):
            self.latest_angle.remove(answer.material, stale)
        self._gears[answer.material] = set(gears)
        for gear, angle in gears.items():
            self.latest_angle.labels(answer.material, gear).set(float("nan") if angle is None else angle)
        self.at_tilt_limit.set(sum(g.status == "at_tilt_limit" for g in answer.gears))
        for warning in answer.warnings:
            self.warnings.labels(warning.kind).inc()

    def render(self) -> bytes:
        return generate_latest(self.registry)
