"""POST /v1/corrections/table: the corrected angles per gear across stock lines, as single calls give them."""

from __future__ import annotations

import numpy as np
import pytest

from tests.service.api_bodies import CORRECTION

LINES = [1.4, 1.8, 2.5, 3.0, 3.7, 4.0, 5.5]


def test_each_column_equals_single_corrections_to_1e_3_deg(shared_client):
    table = shared_client.post("/v1/corrections/table", json={"stock_lines_m": LINES, "matrix": CORRECTION["matrix"]})
    assert table.status_code == 200, table.text
    answer = table.json()
    assert answer["stock_lines_m"] == LINES and answer["reference_stock_line_m"] == 1.4
    assert len(answer["gears"]) == 11 and answer["diagnostics"]["stages"][0]["name"] == "correction"
    for row, line in enumerate(LINES):
        single = shared_client.post("/v1/corrections", json={**CORRECTION, "stock_line_m": line}).json()["gears"]
        for column, gear in zip(answer["gears"], single):
            assert (column["material"], column["gear"]) == (gear["material"], gear["gear"])
            assert column["corrected_angle_deg"][row] == pytest.approx(gear["corrected_angle_deg"], abs=1e-3)
            assert column["status"][row] == gear["status"]


def test_a_table_of_a_thousand_lines_is_answered_and_one_more_is_refused(shared_client):
    lines = np.round(np.linspace(0.0, 6.0, 1000), 6).tolist()
    answer = shared_client.post("/v1/corrections/table", json={"stock_lines_m": lines, "matrix": CORRECTION["matrix"]})
    assert answer.status_code == 200
    assert all(len(g["corrected_angle_deg"]) == 1000 for g in answer.json()["gears"])
    refused = shared_client.post("/v1/corrections/table", json={"stock_lines_m": lines + [3.0],
                                                                 "matrix": CORRECTION["matrix"]})
    assert refused.status_code == 422 and refused.json()["detail"][0]["field"] == "stock_lines_m"


def test_a_stock_line_outside_the_operating_range_names_its_row(shared_client):
    answer = shared_client.post("/v1/corrections/table", json={"stock_lines_m": [2.0, 12.0],
                                                               "matrix": CORRECTION["matrix"]})
    assert answer.status_code == 422
    item = answer.json()["detail"][0]
    assert item["field"] == "stock_lines_m[1]" and "did you mean 1.2 m?" in item["reason"]


def test_every_stock_line_refused_is_named_not_only_the_first(shared_client):
    """Only the first was named: a level-2 system sending 1,000 lines needed a round trip for each one."""
    answer = shared_client.post("/v1/corrections/table", json={"stock_lines_m": [2.0, 12.0, 3.0, -5.0, 30.0, 7.0, 6.5],
                                                               "matrix": CORRECTION["matrix"]})
    assert answer.status_code == 422
    fields = [item["field"] for item in answer.json()["detail"]]
    assert fields == [f"stock_lines_m[{i}]" for i in (1, 3, 4, 5, 6)]
    many = shared_client.post("/v1/corrections/table", json={"stock_lines_m": [9.0] * 30 + [2.0],
                                                             "matrix": CORRECTION["matrix"]}).json()["detail"]
    assert [item["field"] for item in many[:2]] == ["stock_lines_m[0]", "stock_lines_m[1]"]
    assert many[-1] == {"field": "body", "reason": "10 more problems of the same request are not listed",
                        "type": "more_errors"}
