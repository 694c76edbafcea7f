"""What-ifs apart from dumps: a bounded executor (503 with Retry-After beyond it) that dumps never
wait for, a cost cap per request, and the last plots kept.

The executor is saturated deterministically: the what-ifs it runs wait on an event the test
holds (the route's computing function is wrapped), so no assertion depends on timing."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from burden.service.config import Settings
from burden.service.errors import ApiError
from burden.service.routes import corrections, dumps
from burden.service.schemas import MATRIX_EXAMPLE
from burden.service.whatif import Cost, check_cost
from tests.service.api_bodies import CORRECTION, TRAJECTORY, charge_bodies, dump_body
from tests.service.conftest import make_client

HELD = {**CORRECTION, "scene": {"outputs": ["angles", "profile"]}}
"""A correction that charges, so it runs in the executor, not on the event loop."""
PATIENCE_S = 60
"""Only a hung test waits this long for the what-ifs to be admitted."""


@pytest.fixture
def small(tmp_path):
    settings = Settings(db=str(tmp_path / "w.db"), whatif_workers=1, whatif_queue=1)
    with make_client(settings) as client:
        yield client


def wait_until(condition):
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, "the what-ifs were never admitted"
        time.sleep(0.01)


def test_a_full_executor_refuses_what_ifs_with_retry_after_and_dumps_go_on(small, monkeypatch):
    release, held = threading.Event(), corrections.correct

    def held_correct(body, request, chain, matrix):
        if "charge" in chain.scene.stages:  # the executor's what-ifs, not those on the event loop
            release.wait(PATIENCE_S)
        return held(body, request, chain, matrix)

    monkeypatch.setattr(corrections, "correct", held_correct)
    for body in charge_bodies("w", 1):
        assert small.post("/v1/dumps", json=body).status_code == 201
    assert small.get("/v1/dumps/w-0-ore/plot.png").status_code == 200  # drawn now, kept for later
    whatifs = small.app.state.whatifs
    answers = []
    threads = [threading.Thread(target=lambda: answers.append(small.post("/v1/corrections", json=HELD)))
               for _ in range(whatifs.workers + whatifs.queue)]
    for thread in threads:
        thread.start()
    try:
        wait_until(lambda: whatifs.admitted == whatifs.workers + whatifs.queue)
        table = {"stock_lines_m": [2.0, 3.0], "matrix": MATRIX_EXAMPLE}
        for refused in (small.post("/v1/corrections", json=HELD), small.post("/v1/trajectories", json=TRAJECTORY),
                        small.get("/v1/dumps/w-0-coke/plot.png"), small.post("/v1/corrections/table", json=table)):
            assert refused.status_code == 503, refused.text
            item = refused.json()["detail"][0]
            assert item["type"] == "what_ifs_busy" and refused.headers["Retry-After"] == str(item["retry_after_s"])
        assert small.post("/v1/dumps", json=dump_body("w-during", "coke")).status_code == 201
        assert small.get("/healthz").status_code == 200
        assert small.post("/v1/corrections", json=CORRECTION).status_code == 200  # angles only: on the event loop
        assert small.get("/v1/dumps/w-0-ore/plot.png").status_code == 200  # kept: not drawn again
    finally:
        release.set()
        for thread in threads:
            thread.join(PATIENCE_S)
    assert [a.status_code for a in answers] == [200] * len(threads)
    assert 'burden_service_faults_total{kind="what_ifs_busy"} 4.0' in small.get("/metrics").text


def test_the_last_plots_are_kept_and_not_drawn_again(small, monkeypatch):
    drawn = []
    monkeypatch.setattr(dumps, "draw", lambda *args: drawn.append(args[-1]) or b"\x89PNG kept")
    for body in charge_bodies("p", 1):
        small.post("/v1/dumps", json=body)
    for _ in range(3):
        assert small.get("/v1/dumps/p-0-ore/plot.png").content == b"\x89PNG kept"
    assert drawn == ["p-0-ore"]


def gears(rings: int) -> list[dict]:
    """The paper's nine gears (9, outermost, to 1), each of ``rings`` rings."""
    return [{"gear": 9 - i, "angle_deg": 44.0 - 3.0 * i, "rings": rings} for i in range(9)]


def test_a_what_if_over_the_cost_cap_is_a_422_naming_what_makes_it_costly(tmp_path):
    """5,400 rings laid on the surface, about 2,700 units: over a cap of 2,000 (the default 5,000
    leaves any surface charge the schema allows under it; docs/service.md, "A cost cap per request")."""
    costly = {"stock_line_m": 2.0, "matrix": {"ore": gears(100), "coke": gears(100)},
              "scene": {"effects": {"coriolis": True, "landing": "surface"}, "outputs": ["angles", "profile"]}}
    with make_client(Settings(db=str(tmp_path / "burden.db"), whatif_max_cost=2000.0)) as client:
        answer = client.post("/v1/corrections", json=costly)
        assert answer.status_code == 422
        item = answer.json()["detail"][0]
        assert item["type"] == "too_costly" and item["field"] == "matrix" and item["cost"] > item["limit"] == 2000
        # the rings on the surface, not the Coriolis search (about 20 of the 2,700 units), make it costly
        assert item["fields"] == ["matrix", "scene.effects.landing", "scene.outputs"]
        assert "BURDEN_WHATIF_MAX_COST" in item["reason"] and "5,400 rings laid" in item["reason"]
        assert "landing=stock_line" in item["reason"] and "coriolis" not in item["reason"]
        cheaper = {**costly, "scene": {"effects": {"coriolis": True}, "outputs": ["angles", "profile"]}}
        assert client.post("/v1/corrections", json=cheaper).status_code == 200  # flat landing: rings are cheap


def test_a_cost_just_over_the_cap_is_told_as_over_it():
    """2,000.3 units against a cap of 2,000 were told as a cost of 2000 and a limit of 2000.0."""
    check_cost(Cost(2000.0, 1, 0, ("matrix",)), 2000.0)
    with pytest.raises(ApiError) as caught:
        check_cost(Cost(2000.3, 1, 0, ("matrix",)), 2000.0)
    item = caught.value.item
    assert item["cost"] == 2001 and item["limit"] == 2000.0
    assert "cost about 2,001 units" in item["reason"] and "the cap is 2,000 (" in item["reason"]
    with pytest.raises(ApiError) as caught:
        check_cost(Cost(2000.7, 1, 0, ("matrix",)), 2000.5)
    assert caught.value.item["cost"] == 2001 and "the cap is 2,000.5 (" in caught.value.item["reason"]


def test_the_surface_landing_of_the_profile_matchs_charges_is_named_and_only_what_applies_suggested(shared_client):
    matched = {**CORRECTION, "scene": {"correction": "ratio_profile", "effects": {"landing": "surface"}}}
    answer = shared_client.post("/v1/corrections", json=matched)
    assert answer.status_code == 422
    item = answer.json()["detail"][0]
    assert item["type"] == "too_costly" and item["fields"] == ["matrix", "scene.effects.landing", "scene.correction"]
    assert "landing=stock_line" in item["reason"] and "coriolis" not in item["reason"]


def test_the_papers_matrix_with_every_effect_and_output_is_within_the_cap(shared_client):
    body = {"stock_line_m": 2.0, "matrix": MATRIX_EXAMPLE,
            "scene": {"effects": {"coriolis": True, "landing": "surface"},
                      "outputs": ["angles", "trajectories", "profile", "ratio_profile", "layers"]}}
    assert shared_client.post("/v1/corrections", json=body).status_code == 200


def test_the_coriolis_search_is_costed_by_its_grid_streams_and_tolerance():
    from burden.model import BurdenChain, Scene
    from burden.model.charging import ChargingMatrix
    from burden.service.whatif import CORIOLIS_GRID_POINT_COST, CORIOLIS_SEARCH_COST, coriolis_search_cost
    from tests.paper import CONFIG

    def cost(matrix=CONFIG.matrix, coriolis=True, **numerics):
        return coriolis_search_cost(BurdenChain(CONFIG, Scene.build(effects={"coriolis": coriolis},
                                                                    numerics=numerics)), matrix)

    assert cost(coriolis=False) == 0.0
    # The 1 deg grid from the contact angle (17.1 deg here) to 90 deg: 73 points, for ore and coke.
    assert cost() == pytest.approx(CORIOLIS_SEARCH_COST + CORIOLIS_GRID_POINT_COST * 73 * 2)
    ore_only = ChargingMatrix({"ore": CONFIG.matrix.gears["ore"]}, ("ore",))
    assert cost(ore_only) == pytest.approx(CORIOLIS_SEARCH_COST + CORIOLIS_GRID_POINT_COST * 73)
    assert cost(angle_grid_step=np.radians(0.01)) == pytest.approx(CORIOLIS_SEARCH_COST + CORIOLIS_GRID_POINT_COST
                                                                   * 7290 * 2)
    finer = 10 ** 0.5  # 1e-12 is 1e4 times finer: (1e4)^(1/8)
    assert cost(ode_rtol=1e-12) == pytest.approx(finer * (CORIOLIS_SEARCH_COST + CORIOLIS_GRID_POINT_COST * 73 * 2
                                                          * finer))
    assert cost(ode_rtol=1e-4) == cost()


def test_the_coriolis_search_is_named_where_it_is_a_tenth_of_the_cost_or_more():
    from burden.model import BurdenChain, Scene
    from burden.service.whatif import correction_cost
    from tests.paper import CONFIG

    def fields(**scene):
        return correction_cost(BurdenChain(CONFIG, Scene.build(**scene)), CONFIG.matrix).fields

    assert fields(effects={"coriolis": True}) == ("matrix", "scene.effects.coriolis")
    assert fields(effects={"coriolis": True, "landing": "surface"}, outputs=("angles", "profile")) == (
        "matrix", "scene.effects.coriolis", "scene.effects.landing", "scene.outputs")  # about 20 of 66 units
    # test_a_what_if_over_the_cost_cap_is_a_422_naming_what_makes_it_costly: 20 of 2,700 units, not named


def test_the_profile_matching_correction_is_costed_by_the_charges_it_lays():
    from burden.model import BurdenChain, Scene
    from burden.service.whatif import correction_cost, table_cost
    from tests.paper import CONFIG

    eq12 = correction_cost(BurdenChain(CONFIG, Scene.build()), CONFIG.matrix)
    matched = correction_cost(BurdenChain(CONFIG, Scene.build(correction="ratio_profile")), CONFIG.matrix)
    assert eq12.rings_laid == 0 and "scene.correction" not in eq12.fields
    assert matched.rings_laid == 110 * 30 * 3 and "scene.correction" in matched.fields
    assert 300 < matched.units < 1500  # 0.4-0.7 s measured for this matrix
    table = table_cost(BurdenChain(CONFIG, Scene.build()), CONFIG.matrix, 1000)
    assert table.units < 50 and "stock_lines_m" in table.fields  # 20 ms measured


DEEP = {"stock_line_m": 6.0, "matrix": MATRIX_EXAMPLE,
        "scene": {"preset": "original", "outputs": ["angles", "ratio_profile"]}}
"""A what-if whose two default warm-up charges leave the surface still moving 25 mm (the original model
at the deepest operating stock line)."""


def warmup_charges(body: dict, n: int | None) -> dict:
    return {**body, "scene": {**body["scene"], "numerics": {} if n is None else {"warmup_charges": n}}}


def test_a_what_if_takes_the_warm_up_charges_its_warning_asks_for(shared_client):
    unsettled = shared_client.post("/v1/corrections", json=warmup_charges(DEEP, None)).json()
    assert [w["kind"] for w in unsettled["warnings"]] == ["warmup_not_settled"]
    answer = shared_client.post("/v1/corrections", json=warmup_charges(DEEP, 3))
    assert answer.status_code == 200, answer.text
    settled = answer.json()
    assert settled["warnings"] == []
    charge = next(s for s in settled["diagnostics"]["stages"] if s["name"] == "charge")
    assert charge["tolerances"]["warmup_charges"] == 3 and charge["residuals"]["warmup_surface_change_m"] < 0.001
    assert settled["gears"] == unsettled["gears"]  # the correction itself does not charge


@pytest.mark.parametrize("value, kind", [(21, "less_than_equal"), (-1, "greater_than_equal"), (True, "int_type"),
                                         (2.5, "int_from_float")])
def test_a_bad_number_of_warm_up_charges_is_a_422_naming_it(shared_client, value, kind):
    answer = shared_client.post("/v1/corrections", json=warmup_charges(DEEP, value))
    assert answer.status_code == 422
    (item,) = answer.json()["detail"]
    assert item["field"] == "scene.numerics.warmup_charges" and item["type"] == kind


def test_warm_up_charges_past_the_default_are_costed_and_named_among_what_makes_a_what_if_costly(tmp_path):
    """About 6.5 units with the default two warm-up charges, 20.9 with twenty (2.8 and 17.5 ms measured)."""
    with make_client(Settings(db=str(tmp_path / "burden.db"), whatif_max_cost=15.0)) as client:
        item = client.post("/v1/corrections", json=warmup_charges(DEEP, 20)).json()["detail"][0]
        assert item["type"] == "too_costly" and item["cost"] == 21
        assert item["fields"] == ["matrix", "scene.outputs", "scene.numerics.warmup_charges"]
        assert "630 rings laid" in item["reason"] and "lay fewer warm-up charges (2 when omitted)" in item["reason"]
        assert client.post("/v1/corrections", json=warmup_charges(DEEP, None)).status_code == 200
