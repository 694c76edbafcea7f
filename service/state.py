"""The furnace's online burden state, and the dump log it is rebuilt from.

The log is the source of truth. A dump is computed on the current bed, committed to the log with
its answer in one write transaction, and only then swapped in as the new state and answered.
At start the state is rebuilt by replaying the logged requests in log order through the same
chain (deterministic); a snapshot of the bed every ``snapshot_every`` dumps shortens the replay.
Nothing per dump is kept in memory: the state is one immutable bed and a few counters. The
queries are :mod:`burden.service.db`'s, the answers :mod:`burden.service.present`'s; refusals
are domain errors that :mod:`burden.service.errors` turns into HTTP answers.

A replay skips what it cannot use rather than refusing to start: a logged row that no longer
validates or that the model refuses, and a snapshot that does not parse (an older one is used);
:class:`ReplayReport` says what was skipped, for ``/readyz``.

A dump declared void (:meth:`FurnaceState.void`) stays in the log; a void record is appended,
the snapshots it makes stale are dropped in the same transaction, and the state is rebuilt
without it: it equals the state of a log that never held that dump. Nothing is deleted from the log.
"""

from __future__ import annotations

import hashlib
import json
import threading
from dataclasses import dataclass, field, replace
from importlib import metadata

import structlog
from pydantic import ValidationError
from sqlalchemy.exc import IntegrityError

from burden.model.charging import ChargingMatrix
from burden.model.descent import BurdenBed, flat_bed
from burden.model.errors import BurdenError, InvalidInput
from burden.model.furnace_file import FurnaceConfig
from burden.model.scene import OUTPUTS, BurdenChain, ChainResult, RunWarning, Scene

from . import db as log_db
from . import present
from .answers import DumpAnswer, DumpSummary, StateAnswer, VoidAnswer
from .db import Database, DumpRecord, SnapshotRecord, utc_now
from .errors import LogConflict, NotInLog, ServiceFault
from .matrix import to_gears
from .metrics import Metrics
from .schemas import DumpRequest, canonical_body

DUMP_OUTPUTS = ("angles", "ratio_profile", "layers")
"""What a dump computes: the corrected gears, the ratio after an ore dump, the layers."""

LISTED_SKIPS = 20
"""Skipped rows listed by :class:`ReplayReport` (all are counted and logged)."""

log = structlog.get_logger("burden.service")


def canonical_json(value, sort_keys: bool = True) -> str:
    """Compact JSON; sorted keys make equal bodies equal text (for the retry check)."""
    return json.dumps(value, sort_keys=sort_keys, separators=(",", ":"), allow_nan=False)


def state_key(chain: BurdenChain) -> str:
    """Fingerprint of what the burden state depends on: the furnace's geometry, materials and
    charging limits, the dump scene (its correction included) and the model version.

    Not the furnace file's name nor its nominal matrix: every dump carries its own gears, so an
    edit of the default matrix keeps the snapshots. A snapshot is used only under the same key;
    otherwise the log is replayed from the start.
    """
    furnace = {**present.plain(chain.config), "matrix": list(chain.config.matrix.sequence)}
    furnace.pop("name")
    described = {"furnace": furnace, "scene": present.plain(chain.scene), "correction": chain.correction,
                 "version": metadata.version("burden")}
    return hashlib.sha256(canonical_json(described).encode()).hexdigest()


@dataclass(frozen=True)
class StateView:
    """The state as one immutable value, swapped whole after each committed dump or void.

    ``last_seq`` is the log's last dump, void or not; ``last_dump_id`` and ``last_material`` are
    those of the last dump charged (not void), whose bed ``bed`` is.
    """

    bed: BurdenBed
    last_seq: int
    dumps_logged: int
    dumps_voided: int = 0
    last_dump_id: str | None = None
    last_material: str | None = None


@dataclass
class ReplayReport:
    """What a replay used and skipped: the snapshot it started from (0: none), the dumps replayed,
    the logged rows skipped with the reason (the first :data:`LISTED_SKIPS`) and the snapshots
    that did not parse."""

    from_seq: int = 0
    replayed: int = 0
    rows_skipped: int = 0
    skipped: list[tuple[int, str]] = field(default_factory=list)
    snapshots_refused: list[int] = field(default_factory=list)

    def skip(self, seq: int, reason: str):
        self.rows_skipped += 1
        if len(self.skipped) < LISTED_SKIPS:
            self.skipped.append((seq, reason))
        log.error("replay_refused", seq=seq, reason=reason)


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
        self.key = state_key(self.chain)
        self.snapshot_every = snapshot_every
        self.metrics = metrics
        self.lock = threading.Lock()
        self.view = StateView(self.initial_bed(), 0, 0)
        self.replay = ReplayReport()
        self.unsure = False
        """A write, or the rebuild after a void, failed: whether the state is the log's is checked
        before the next write."""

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
            self._ready(db)
            stored = self._stored(db, request.dump_id, body, digest)
            if stored is not None:
                return stored, True
            view = self.view
            result = self.run(request, view.bed)
            try:
                answer, seq = self._commit(db, request, body, digest, result, self._sequence_warnings(request))
            except IntegrityError:  # the same dump_id committed by another process meanwhile
                return self._stored(db, request.dump_id, body, digest), True
            except ServiceFault:
                self.unsure = True
                raise
            db.health.dump_committed()
            self.view = replace(view, bed=result.bed, last_seq=seq, dumps_logged=view.dumps_logged + 1,
                                last_dump_id=request.dump_id, last_material=request.material)
            self.metrics.dumps_in_log.set(self.view.dumps_logged)
        self.metrics.dumps.labels(request.material).inc()
        self.metrics.observe_stages(result.diagnostics)
        self.metrics.observe_dump(request.stock_line_m, answer)
        return answer, False

    def _ready(self, db: Database):
        """Before a write: refuse a damaged log or files that changed, and catch up after a write whose
        fate is unknown."""
        db.health.refuse_if_corrupt()
        db.check_files()
        if self.unsure:
            self._catch_up(db)

    def check_files(self, db: Database):
        """For ``/readyz``: the check of the log's files that a write makes first. A write-ahead log's
        header read while this process's writer rewrites it (SQLite does when it starts the log afresh,
        once all of it is copied into the database) can be half old, half new, and look damaged: what
        looks wrong is read again under the dump lock, where no write runs, before it is noted as a
        fault; what looks right needs no lock, so the probe does not wait behind each dump."""
        if db.files_problem() is not None:
            with self.lock:
                db.check_files()

    def _sequence_warnings(self, request: DumpRequest) -> tuple[RunWarning, ...]:
        """A material charged twice in a row against a charging sequence that alternates."""
        view, sequence = self.view, self.config.matrix.sequence
        if view.last_material != request.material or len(set(sequence)) < 2:
            return ()
        return (RunWarning("charged_twice", (
            f"{request.material} is charged twice in a row (dump {view.last_dump_id} before it was "
            f"{request.material} too) against the furnace's sequence {', '.join(sequence)}: is a dump missing "
            "or mislabelled?"), request.material),)

    def void(self, db: Database, dump_id: str, reason: str) -> tuple[VoidAnswer, bool]:
        """Declare dump ``dump_id`` void for ``reason``: append a void record, drop the snapshots it
        makes stale, rebuild the state without it. Returns the void and whether it was one already
        (a retry with the same reason). Raises :class:`NotInLog`, or :class:`LogConflict` for a dump
        voided for another reason."""
        with self.lock:
            self._ready(db)
            with db.read_session() as session:
                row, void = log_db.find_dump_and_void(session, dump_id)
            if row is None:
                raise not_in_log(dump_id)
            if void is not None:
                if void.reason != reason:
                    raise LogConflict("reason", f"dump {dump_id!r} was voided at {void.voided_at} for another reason: "
                                                f"{void.reason!r}", ["reason"])
                return present.void_answer(row, void), True
            try:
                with db.write_session() as session, session.begin():
                    void = log_db.add_void(session, row.seq, reason)
                self.rebuild(db)  # a fault here leaves the void logged and the state still charging its dump
            except ServiceFault:
                self.unsure = True
                raise
        log.info("dump_voided", dump_id=dump_id, seq=row.seq, reason=reason)
        return present.void_answer(row, void), False

    def _stored(self, db: Database, dump_id: str, body: dict, digest: str) -> dict | None:
        with db.read_session() as session:
            row, void = log_db.find_dump_and_void(session, dump_id)
        if row is None:
            return None
        if void is not None:
            raise LogConflict("dump_id", f"dump {dump_id!r} was voided at {void.voided_at} ({void.reason}); a void "
                                         "dump is not charged again: send the charge under a new dump_id", [])
        if row.request_sha256 != digest:
            # compared as canonical: an earlier version logged measured_at in the offset it was sent in
            logged = canonical_body(db.logged_json(row.request_json, dump_id))
            differing = sorted(k for k in set(logged) | set(body) if logged.get(k) != body.get(k))
            if differing:
                raise LogConflict("dump_id", f"dump {dump_id!r} was logged with another body; differing fields: "
                                             f"{', '.join(differing)}", differing)
        self.metrics.retries.inc()
        return db.logged_json(row.answer_json, dump_id)

    def _catch_up(self, db: Database):
        """After a failed write or rebuild: rebuild the state if the log holds a dump or a void it lacks."""
        with db.read_session() as session:
            extent = log_db.log_extent(session)
        if (extent.last_seq, extent.voided) != (self.view.last_seq, self.view.dumps_voided):
            log.warning("state_catching_up", logged_seq=extent.last_seq, state_seq=self.view.last_seq)
            self.rebuild(db)
        self.unsure = False

    def _commit(self, db: Database, request: DumpRequest, body: dict, digest: str, result: ChainResult,
                said: tuple[RunWarning, ...]):
        with db.write_session() as session, session.begin():
            row = DumpRecord(dump_id=request.dump_id, material=request.material, stock_line_m=request.stock_line_m,
                             batch_mass_kg=request.batch_mass_kg, measured_at=request.measured_at,
                             logged_at=utc_now(), request_sha256=digest, request_json=canonical_json(body),
                             answer_json="")
            session.add(row)
            session.flush()
            summary = DumpSummary.model_validate(row, from_attributes=True)
            answer = present.dump_answer(summary, result, said)
            # sort_keys=False: a retry's answer reads the same as the first
            row.answer_json = canonical_json(answer.model_dump(mode="json", exclude_unset=True), sort_keys=False)
            if self.snapshot_every and row.seq % self.snapshot_every == 0:
                session.merge(self._snapshot(row.seq, result.bed))  # a cache: a stale row under its key is replaced
        return answer, row.seq

    def _snapshot(self, seq: int, bed: BurdenBed) -> SnapshotRecord:
        return SnapshotRecord(seq=seq, state_key=self.key, created_at=utc_now(), bed_json=canonical_json(bed.to_dict()))

    def rebuild(self, db: Database) -> int:
        """Replay the log (from the newest usable snapshot) into the state; returns dumps replayed."""
        with db.read_session() as session:
            extent = log_db.log_extent(session)
        bed, report = self.bed_before(db, extent.last_seq + 1)
        charged = extent.last_charged
        self.view = StateView(bed, extent.last_seq, extent.count, extent.voided, charged and charged.dump_id,
                              charged and charged.material)
        self.replay = report
        self.metrics.replayed.set(report.replayed)
        self.metrics.replay_failures.set(report.rows_skipped)
        self.metrics.dumps_in_log.set(extent.count)
        self.metrics.dumps_voided.set(extent.voided)
        if self.snapshot_every and report.replayed >= self.snapshot_every:
            with db.write_session() as session, session.begin():
                session.merge(self._snapshot(extent.last_seq, bed))
        log.info("state_rebuilt", dumps_logged=extent.count, replayed=report.replayed, from_seq=report.from_seq,
                 rows_skipped=report.rows_skipped, snapshots_refused=report.snapshots_refused, state_key=self.key)
        return report.replayed

    def bed_before(self, db: Database, seq: int) -> tuple[BurdenBed, ReplayReport]:
        """The bed just before dump ``seq``, and what the replay to it used and skipped."""
        report = ReplayReport()
        with db.read_session() as session:
            bed = self._newest_snapshot(session, seq, report)
            for row in log_db.logged_requests(session, report.from_seq, seq):
                try:
                    bed = self.run(DumpRequest.from_log(row.request_json), bed).bed
                except ValidationError as exc:
                    report.skip(row.seq, f"no longer a valid dump: {exc.errors()[0]['msg']} "
                                         f"({'.'.join(map(str, exc.errors()[0]['loc']))})")
                except BurdenError as exc:
                    report.skip(row.seq, f"refused by the model: {exc}")
                else:
                    report.replayed += 1
        return bed, report

    def _newest_snapshot(self, session, seq: int, report: ReplayReport) -> BurdenBed:
        """The bed of the newest snapshot before ``seq`` that parses (noting those that do not),
        else the initial bed."""
        for snapshot in log_db.snapshots_before(session, self.key, seq):
            try:
                bed = BurdenBed.from_dict(json.loads(snapshot.bed_json))
            except ValueError as exc:  # a JSON error or a bed that is not one (InvalidInput)
                report.snapshots_refused.append(snapshot.seq)
                log.error("snapshot_refused", seq=snapshot.seq, reason=str(exc))
                continue
            report.from_seq = snapshot.seq
            return bed
        return self.initial_bed()

    def replay_for_plot(self, db: Database, dump_id: str) -> ChainResult:
        """Dump ``dump_id`` computed again on the bed it was laid on, with every output."""
        with db.read_session() as session:
            row = log_db.find_dump(session, dump_id)
        if row is None:
            raise not_in_log(dump_id)
        try:
            request = DumpRequest.from_log(row.request_json)
        except ValidationError:
            raise InvalidInput("dump_id", f"dump {dump_id!r} cannot be drawn: its logged request is not one this "
                                          "version reads (the replay at start skipped it too)") from None
        return self.run(request, self.bed_before(db, row.seq)[0], self.plot_chain)

    def describe(self) -> StateAnswer:
        """The current state for GET /v1/state."""
        return present.state_answer(self.view, self.config, self.key)


def not_in_log(dump_id: str) -> NotInLog:
    return NotInLog("dump_id", f"no dump {dump_id!r} in the log")
