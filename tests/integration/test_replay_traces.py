"""Every trace in deploy/traces replayed into one deployment: answers, the dump log, the angles."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from burden.service.replay import ACCEPTED, read_trace

ANGLE_TOLERANCE_DEG = 1e-3
"""Ten times the root search's default tolerance (1e-4 deg)."""
DISTINCT_STOCK_LINES_M = 1e-3
"""Two dumps whose stock lines differ by less than a stock rod's resolution are not compared."""


def outcomes_of(replayed, trace):
    return [o for o in replayed.report.outcomes if o.trace == trace]


def test_every_row_of_every_trace_is_played_and_comes_out_as_the_trace_expects(replayed, trace_files):
    played = defaultdict(int)
    for o in replayed.report.outcomes:
        played[o.trace] += 1
    assert dict(played) == {p.name: len(read_trace(p).rows) for p in trace_files}
    unexpected = [f"{o.trace}:{o.line} {o.dump_id} expected {o.expect}, got {o.kind}: {o.reason}"
                  for o in replayed.report.outcomes if not o.expected]
    assert unexpected == []
    assert replayed.report.ok


def test_the_good_traces_are_accepted_whole(replayed, trace_files):
    for path in trace_files:
        if path.name != "bad_rows.csv":
            assert {o.kind for o in outcomes_of(replayed, path.name)} == {ACCEPTED}, path.name


# What each bad row's refusal must name: the field, or the physics.
REFUSALS = {
    "bad-0006": ("http_422", "operating stock lines"),  # -1.5 m: above the furnace's operating range
    "bad-0007": ("http_422", "stock_line_m"),      # NaN
    "bad-0008": ("http_422", "batch_mass_kg"),     # negative
    "bad-0009": ("http_422", "batch_mass_kg"),     # zero
    "bad-0010": ("http_422", "material"),          # slag
    "bad-0012": ("http_422", "angle_deg"),         # 95 deg
    "bad-0013": ("http_422", "rings"),             # 0 rings
    "bad-0014": ("http_422", "stock_line_m"),      # Infinity
}
CLIENT_SIDE = {4: "stock_line_m: missing", 5: "batch_mass_kg: missing", 6: "dump_id: missing",
               7: "stock_line_m: not a number", 13: "matrix: 3 angles, 2 ring counts"}


def test_bad_rows_are_refused_naming_the_field_and_the_replay_goes_on(replayed):
    rows = outcomes_of(replayed, "bad_rows.csv")
    refused = {o.dump_id: o for o in rows if o.kind.startswith("http_4")}
    for dump_id, (kind, words) in REFUSALS.items():
        assert refused[dump_id].kind == kind and words in refused[dump_id].reason, refused[dump_id]
    client_side = {o.line: o.reason for o in rows if o.kind.startswith("client:")}
    assert set(client_side) == set(CLIENT_SIDE)
    assert all(client_side[line].startswith(reason) for line, reason in CLIENT_SIDE.items())
    conflict = [o for o in rows if o.kind == "http_409"]
    assert [o.dump_id for o in conflict] == ["bad-0002"] and "bad-0002" in conflict[0].reason
    assert [o.kind for o in rows[-2:]] == [ACCEPTED, ACCEPTED]


def test_the_dump_log_holds_exactly_the_accepted_dumps(replayed):
    first_accepted = {}
    for o in replayed.report.accepted:
        first_accepted.setdefault(o.dump_id, o)
    before = {d["dump_id"] for d in replayed.log_before}
    after = [d["dump_id"] for d in replayed.log_after]
    assert len(after) == len(set(after)), "a dump is logged twice"
    assert set(after) == before | set(first_accepted)
    new = [d for d in replayed.log_after if d["dump_id"] not in before]
    assert len(new) == len(set(first_accepted) - before)
    assert all(d["stock_line_m"] == first_accepted[d["dump_id"]].stock_line_m for d in new)
    assert [d["seq"] for d in replayed.log_after] == sorted(d["seq"] for d in replayed.log_after)


def test_a_retry_logs_nothing_and_the_conflicting_body_changes_nothing(replayed, client):
    stored = client.get("/v1/dumps/bad-0002").json()
    assert stored["request"]["stock_line_m"] == 1.39
    assert sum(d["dump_id"] == "bad-0002" for d in replayed.log_after) == 1


def angle_groups(replayed):
    """Stock lines and corrected angles of the accepted dumps, per material and nominal matrix."""
    groups = defaultdict(list)
    for o in replayed.report.accepted:
        nominal = tuple((g["gear"], g["angle_deg"]) for g in o.gears)
        groups[(o.material, nominal)].append((o.stock_line_m, [g["corrected_angle_deg"] for g in o.gears]))
    return {key: (np.array([h for h, _ in rows]), np.array([a for _, a in rows])) for key, rows in groups.items()}


def test_a_deeper_stock_line_gives_smaller_corrected_angles_at_every_gear(replayed):
    pairs = 0
    for (material, nominal), (depth, angles) in angle_groups(replayed).items():
        deeper = depth[:, None] - depth[None, :] > DISTINCT_STOCK_LINES_M
        not_smaller = (angles[:, None, :] - angles[None, :, :] >= 0) & deeper[:, :, None]
        bad = np.argwhere(not_smaller)
        assert bad.size == 0, [(material, depth[i], depth[j], nominal[g]) for i, j, g in bad[:5]]
        pairs += int(deeper.sum())
    assert pairs > 5000


def test_at_the_specified_stock_line_the_nominal_angles_come_back(replayed):
    specified = replayed.furnace["charging"]["reference_stock_line_m"]
    checked = defaultdict(int)
    for (material, nominal), (depth, angles) in angle_groups(replayed).items():
        at_line = depth == specified
        expected = np.array([a for _, a in nominal])
        assert np.abs(angles[at_line] - expected).max(initial=0.0) <= ANGLE_TOLERANCE_DEG
        checked[material] += int(at_line.sum())
    assert checked["coke"] >= 1 and checked["ore"] >= 1


@pytest.mark.parametrize("trace, deepest_m, recovers", [("slip.csv", 2.8, True), ("drift.csv", 2.2, False)])
def test_a_slip_or_a_drift_pulls_every_gear_inwards_until_the_line_recovers(replayed, trace, deepest_m, recovers):
    accepted = [o for o in outcomes_of(replayed, trace) if o.kind == ACCEPTED]
    deepest = max(accepted, key=lambda o: o.stock_line_m)
    assert deepest.stock_line_m >= deepest_m
    assert all(g["corrected_angle_deg"] < g["angle_deg"] - 1.0 for g in deepest.gears)
    back = all(abs(g["corrected_angle_deg"] - g["angle_deg"]) < 0.5 for g in accepted[-1].gears)
    assert back is recovers


def test_the_deployment_refuses_a_request_that_names_another_site(client):
    """DNS rebinding: the compose and podman rigs list the name they reach the service by, and a
    ``burden serve`` on 127.0.0.1 answers to its loopback names only."""
    answer = client.get("/readyz", headers={"Host": "rebound.example"})
    assert answer.status_code == 400
    assert answer.json()["detail"][0]["type"] == "host_not_allowed"
