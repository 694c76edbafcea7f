"""The furnace's online burden state, and the dump log it is rebuilt from.

The log is the source of truth. A dump is computed on the current bed, committed to the log with
its answer in one write transaction, and only then swapped in as the new state and answered.
At start the state is rebuilt by replaying the logged requests in log order through the same
chain (deterministic); a snapshot of the bed every ``snapshot_every`` dumps shortens the replay.
Nothing per dump is kept in memory: the state is one immutable bed and a few counters. The
queries are :mod:`burden.service.db`'s, the answers :mod:`burden.service.present`'s; refusals
are domain errors that :mod:`burden.service.errors` turns into HTTP answers.
"""

from __future__ import annotations

import hashlib
import json
import threading
from dataclasses import dataclass, replace
from importlib import metadata

import structlog
from sqlalchemy.exc import IntegrityError

from burden.model.charging import ChargingMatrix
from burden.model.descent import BurdenBed, descend_to_stock_line, flat_bed
from burden.model.errors import BurdenError
from burden.model.furnace_file import FurnaceConfig
from burden.model.landing import BurdenSurface
from burden.model.scene import OUTPUTS, BurdenChain, ChainResult, Scene

from . import db as log_db
from . import present
from .answers import DumpAnswer, DumpSummary, StateAnswer
from .db import Database, DumpRecord, SnapshotRecord, utc_now
from .errors import LogConflict, NotInLog
from .matrix import to_gears
from .metrics import Metrics
from .schemas import DumpRequest

DUMP_OUTPUTS = ("angles", "ratio_profile", "layers")
"""What a dump computes: the corrected gears, the ratio after an ore dump, the layers."""

log = structlog.get_logger("burden.service")


def canonical_json(value, sort_keys: bool = True) -> str:
    """Compact JSON; sorted keys make equal bodies equal text (for the retry check)."""
    return json.dumps(value, sort_keys=sort_keys, separators=(",", ":"), allow_nan=False)


def state_key(config: FurnaceConfig, scene: Scene) -> str:
    """Fingerprint of what a replay depends on: furnace, dump scene and model version.

    A snapshot is used only under the same key; otherwise the log is replayed from the start.
    """
    described = {"furnace": present.plain(config), "scene": present.plain(scene),
                 "version": metadata.version("burden")}
    return hashlib.sha256(canonical_json(described).encode()).hexdigest()


@dataclass(frozen=True)
class StateView:
    """The state as one immutable value, swapped whole after each committed dump."""

    bed: BurdenBed
    last_seq: int
    last_dump_id: str | None
    dumps_logged: int


class FurnaceState:
    """The one furnace this process serves: its chain, its current bed and the dump lock.

    Parameters
    ----------
    config : FurnaceConfig
    scene : Scene
        Effects and numerics of every dump; its outputs are replaced by :data:`DUMP_OUTPUTS`.
    snapshot_every : int
        Write a snapshot of the bed every this many dumps (0: never).
    metrics : Metrics
    """

    def __init__(self, config: FurnaceConfig, scene: Scene, snapshot_every: int, metrics: Metrics):
        self.config = config
        self.chain = BurdenChain(config, replace(scene, outputs=DUMP_OUTPUTS))
        self.plot_chain = BurdenChain(config, replace(scene, outputs=tuple(OUTPUTS)))
        self.key = state_key(config, self.chain.scene)
        self.snapshot_every = snapshot_every
        self.metrics = metrics
        self.lock = threading.Lock()
        self.view = StateView(self.initial_bed(), 0, None, 0)

    def initial_bed(self) -> BurdenBed:
        """A level bed at the reference stock line: the state before the first dump."""
        return flat_bed(self.config.furnace, self.config.reference_stock_line, self.chain.scene.numerics.grid_cells)

    def run(self, request: DumpRequest, bed: BurdenBed, chain: BurdenChain | None = None) -> ChainResult:
        """One dump on ``bed``: its gears corrected for its stock line, its batch laid."""
        matrix = ChargingMatrix({request.material: to_gears(request.matrix)}, (request.material,))
        return (chain or self.chain).run(request.stock_line_m, matrix=matrix,
                                         batches=[(request.material, request.batch_mass_kg)], bed=bed)

    def record(self, db: Database, request: DumpRequest) -> tuple[DumpAnswer | dict, bool]:
        """Log ``request`` and answer it, or answer a retry from the log.

        Returns the answer (a retry's as stored) and whether it is a retry. Raises
        :class:`LogConflict` for a known ``dump_id`` with another body, and the model's error for
        an impossible dump; neither logs anything.
        """
        body = request.canonical()
        digest = hashlib.sha256(canonical_json(body).encode()).hexdigest()
        with self.lock:
            stored = self._stored(db, request.dump_id, body, digest)
            if stored is not None:
                return stored, True
            view = self.view
            result = self.run(request, view.bed)
            try:
                answer, seq = self._commit(db, request, body, digest, result)
            except IntegrityError:  # the same dump_id committed by another process meanwhile
                return self._stored(db, request.dump_id, body, digest), True
            self.view = StateView(result.bed, seq, request.dump_id, view.dumps_logged + 1)
            self.metrics.dumps_in_log.set(self.view.dumps_logged)
        self.metrics.dumps.labels(request.material).inc()
        self.metrics.observe_stages(result.diagnostics)
        return answer, False

    def _stored(self, db: Database, dump_id: str, body: dict, digest: str) -> dict | None:
        with db.read_session() as session:
            row = log_db.find_dump(session, dump_id)
        if row is None:
            return None
        if row.request_sha256 != digest:
            logged = json.loads(row.request_json)
            differing = sorted(k for k in set(logged) | set(body) if logged.get(k) != body.get(k))
            raise LogConflict("dump_id", f"dump {dump_id!r} was logged with another body; differing fields: "
                                         f"{', '.join(differing)}", differing)
        self.metrics.retries.inc()
        return json.loads(row.answer_json)

    def _commit(self, db: Database, request: DumpRequest, body: dict, digest: str, result: ChainResult):
        with db.write_session() as session, session.begin():
            row = DumpRecord(dump_id=request.dump_id, material=request.material, stock_line_m=request.stock_line_m,
                             batch_mass_kg=request.batch_mass_kg, measured_at=body["measured_at"],
                             logged_at=utc_now(), request_sha256=digest, request_json=canonical_json(body),
                             answer_json="")
            session.add(row)
            session.flush()
            summary = DumpSummary.model_validate(row, from_attributes=True)
            answer = present.dump_answer(summary, result)
            # sort_keys=False: a retry's answer reads the same as the first
            row.answer_json = canonical_json(answer.model_dump(mode="json", exclude_unset=True), sort_keys=False)
            if self.snapshot_every and row.seq % self.snapshot_every == 0:
                session.add(self._snapshot(row.seq, result.bed))
        return answer, row.seq

    def _snapshot(self, seq: int, bed: BurdenBed) -> SnapshotRecord:
        return SnapshotRecord(seq=seq, state_key=self.key, created_at=utc_now(), bed_json=canonical_json(bed.to_dict()))

    def rebuild(self, db: Database) -> int:
        """Replay the log (from the newest usable snapshot) into the state; returns dumps replayed."""
        with db.read_session() as session:
            extent = log_db.log_extent(session)
        bed, start, replayed = self.bed_before(db, extent.last_seq + 1)
        self.view = StateView(bed, extent.last_seq, extent.last_dump_id, extent.count)
        self.metrics.replayed.set(replayed)
        self.metrics.dumps_in_log.set(extent.count)
        if self.snapshot_every and replayed >= self.snapshot_every:
            with db.write_session() as session, session.begin():
                session.merge(self._snapshot(extent.last_seq, bed))
        log.info("state_rebuilt", dumps_logged=extent.count, replayed=replayed, from_seq=start, state_key=self.key)
        return replayed

    def bed_before(self, db: Database, seq: int) -> tuple[BurdenBed, int, int]:
        """The bed just before dump ``seq``, the seq of the snapshot it was replayed from (0: none)
        and how many dumps were replayed."""
        with db.read_session() as session:
            snapshot = log_db.latest_snapshot(session, self.key, seq)
            bed = BurdenBed.from_dict(json.loads(snapshot.bed_json)) if snapshot else self.initial_bed()
            start = snapshot.seq if snapshot else 0
            replayed = failures = 0
            for row in log_db.logged_requests(session, start, seq):
                replayed += 1
                try:
                    bed = self.run(DumpRequest.model_validate_json(row.request_json), bed).bed
                except BurdenError as exc:
                    failures += 1
                    log.error("replay_refused", seq=row.seq, field=exc.field, reason=exc.reason)
        if failures:
            self.metrics.replay_failures.set(failures)
        return bed, start, replayed

    def replay_for_plot(self, db: Database, dump_id: str) -> ChainResult:
        """Dump ``dump_id`` computed again on the bed it was laid on, with every output."""
        with db.read_session() as session:
            row = log_db.find_dump(session, dump_id)
        if row is None:
            raise not_in_log(dump_id)
        bed = self.bed_before(db, row.seq)[0]
        return self.run(DumpRequest.model_validate_json(row.request_json), bed, self.plot_chain)

    def surface(self, bed: BurdenBed, stock_line: float) -> BurdenSurface:
        """The current burden surface descended to ``stock_line`` [m], as the next dump would meet it."""
        return descend_to_stock_line(bed, self.config.furnace, stock_line)[0].surface(self.config.furnace)

    def describe(self) -> StateAnswer:
        """The current state for GET /v1/state."""
        view = self.view
        return present.state_answer(view.bed, self.config, view.dumps_logged, view.last_seq, view.last_dump_id,
                                    self.key)


def not_in_log(dump_id: str) -> NotInLog:
    return NotInLog("dump_id", f"no dump {dump_id!r} in the log")
