"""The operator page (``/ui``) and the offline API docs in-process: what they show, and that every
asset they load is the service's own and answers 200."""

from __future__ import annotations

import re
from urllib.parse import urljoin, urlsplit

import pytest

from burden.service import present
from burden.service.config import Settings
from burden.service.routes.ui import REFRESH_S, TEMPLATES, gear_notes, history_charts
from burden.service.ui_chart import Series, line_chart, nice_ticks
from tests.paper import CONFIG
from tests.service.api_bodies import charge_bodies, dump_body
from tests.service.conftest import make_client
from tests.service.page_assets import css_urls, loaded_urls

PAGES = ("/ui", "/docs", "/redoc")


def assets_of(client, page: str) -> dict[str, int]:
    """Every URL ``page`` loads, followed into the stylesheets it loads, with its status code."""
    pending, seen = [urljoin("http://testserver", u) for u in loaded_urls(client.get(page).text)], {}
    while pending:
        url = pending.pop()
        if url in seen:
            continue
        parts = urlsplit(url)
        assert (parts.scheme, parts.netloc) == ("http", "testserver"), f"{page} loads {url} from another host"
        answer = client.get(parts.path + (f"?{parts.query}" if parts.query else ""))
        seen[url] = answer.status_code
        if answer.headers.get("content-type", "").startswith("text/css"):
            pending += [urljoin(url, u) for u in css_urls(answer.text)]
    return seen


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """An app with an API key and three dumps in its log, read without the key."""
    settings = Settings(db=str(tmp_path_factory.mktemp("ui") / "burden.db"), api_key="s3cret")
    with make_client(settings) as client:
        answers = [client.post("/v1/dumps", json=body, headers={"X-API-Key": "s3cret"}).json()
                   for body in charge_bodies("ui", 1) + [dump_body("ui-last", "coke", 2.6)]]
        yield client, answers


@pytest.mark.parametrize("page", PAGES)
def test_every_asset_of_the_pages_is_the_services_own_and_answers_200(logged, page):
    client, _ = logged
    assets = assets_of(client, page)
    assert assets, f"{page} loads nothing: the parser missed its assets"
    assert set(assets.values()) == {200}, assets


def test_the_docs_load_swagger_ui_and_redoc_from_the_package(logged):
    client, _ = logged
    for page, script in (("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")):
        assert any(u.endswith(script) for u in loaded_urls(client.get(page).text)), page
    bundle = client.get("/static-offline-docs/swagger-ui-bundle.js")
    assert bundle.status_code == 200 and b"SwaggerUIBundle" in bundle.content


def test_the_page_shows_the_latest_dump_and_each_gears_angles_without_a_key(logged):
    client, answers = logged
    page = client.get("/ui")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    latest = answers[-1]
    assert f'<span id="latest-dump-id" class="dump-id">{latest["dump_id"]}</span>' in page.text
    table = page.text.split('id="latest-gears"', 1)[1].split("</table>", 1)[0]
    for gear in latest["gears"]:
        assert f"<td>{gear['angle_deg']:.2f}</td>" in table
        assert f'<td class="corrected">{gear["corrected_angle_deg"]:.2f}</td>' in table
    assert f'src="/v1/dumps/{latest["dump_id"]}/plot.png"' in page.text
    assert f'<a id="profile-link" href="/v1/dumps/{latest["dump_id"]}/plot.png"' in page.text  # full size
    for answer in answers:
        assert f"<td>{answer['dump_id']}</td>" in page.text.split('id="recent-dumps"', 1)[1]


def test_the_live_part_is_the_page_without_its_frame(logged):
    client, answers = logged
    live = client.get("/ui/live").text
    assert f'data-latest-dump="{answers[-1]["dump_id"]}"' in live
    assert "<html" not in live and 'id="profile"' not in live  # the picture is not swapped with it
    assert '<p class="badge ready" id="readiness">ready</p>' in live


def test_the_charts_draw_the_stock_line_and_every_gear_of_the_last_dumps(logged):
    client, _ = logged
    charts = client.get("/ui/live").text.split('<section class="history">', 1)[1]
    assert charts.count('<polyline class="series stock-line"') == 1
    assert charts.count('<circle class="dot stock-line"') == 3
    assert charts.count('<polyline class="series coke gear-') == 6
    assert charts.count('<polyline class="series ore gear-') == 5


def test_a_page_without_dumps_says_so(client):
    page = client.get("/ui").text
    assert "No dump logged yet." in page and 'data-dump-id="" ' in page and "hidden>" in page
    assert '<a id="profile-link">' in page  # no picture to open


def test_an_unknown_asset_is_a_404(logged):
    client, _ = logged
    assert client.get("/ui/static/app.py").status_code == 404
    assert client.get("/ui/static/ui.css").headers["content-type"].startswith("text/css")


GEAR = {"status": "ok", "wall_collision": False, "collision_depth_m": None, "attenuation_extrapolated": False}


def test_gear_notes_name_the_status_and_each_warning():
    assert gear_notes(GEAR) == []
    noted = gear_notes({**GEAR, "status": "nominal_past_peak", "wall_collision": True, "collision_depth_m": 3.75,
                        "attenuation_extrapolated": True, "warnings": ["wall_collision", "attenuation_extrapolated"]})
    assert noted == ["nominal past peak", "wall collision at 3.75 m", "k extrapolated beyond its fit"]
    held = gear_notes({**GEAR, "status": "at_tilt_limit", "warnings": ["at_tilt_limit", "charged_twice"]})
    assert held == ["at tilt limit", "charged twice"]


def test_a_warnings_list_in_a_logged_answer_is_shown_with_its_gear(logged):
    _, answers = logged
    latest = {**answers[-1], "warnings": [{"kind": "charged_twice", "message": "ore is charged twice in a row",
                                           "material": "ore", "gear": None}]}
    latest["gears"] = [{**latest["gears"][0], "warnings": ["wall_collision"], "collision_depth_m": 3.6},
                       *latest["gears"][1:]]
    ready = {"status": "ready", "database": "ok", "revision": "0002", "head": "0002", "dumps_logged": 3}
    html = TEMPLATES.get_template("ui_live.html").render(
        furnace=present.furnace_answer(CONFIG, "default", "k"), ready=ready, latest=latest, recent=[latest],
        charts=history_charts([latest]), refresh_s=REFRESH_S, rendered_at="now", gear_notes=gear_notes)
    assert '<p class="warning">ore is charged twice in a row</p>' in html
    first_row = html.split('id="latest-gears"', 1)[1].split("</tr>", 2)[1]
    assert '<td class="notes">wall collision at 3.60 m</td>' in first_row and '<tr class="warn">' in first_row


def test_ticks_are_round_cover_the_values_and_never_read_minus_zero():
    assert nice_ticks(1.43, 3.61) == [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    assert nice_ticks(2.0, 2.0)[0] <= 2.0 <= nice_ticks(2.0, 2.0)[-1]
    chart = line_chart("t", [Series("s", "s", [(0, -0.3), (1, 0.4)])], ["a", "b"])
    assert "0" in [label for _, label in chart.y_ticks] and "-0" not in [label for _, label in chart.y_ticks]


def test_a_null_breaks_a_line_and_a_depth_axis_runs_downward():
    chart = line_chart("t", [Series("s", "s", [(0, 1.0), (1, None), (2, 2.0), (3, 3.0)])], list("abcd"),
                       downward=True)
    assert [len(line.points.split()) for line in chart.lines] == [1, 2]
    ys = [float(p.split(",")[1]) for line in chart.lines for p in line.points.split()]
    assert ys == sorted(ys)  # deeper is lower on the screen


def test_a_void_dump_is_marked_left_out_of_the_charts_and_never_the_latest(client):
    for body in charge_bodies("v", 1):
        assert client.post("/v1/dumps", json=body).status_code == 201
    reason = '<script>alert(1)</script> & "logged twice"'
    assert client.post("/v1/dumps/v-0-ore/void", json={"reason": reason}).status_code == 201
    page = client.get("/ui").text
    assert client.get("/v1/state").json()["last_dump_id"] == "v-0-coke"
    assert '<span id="latest-dump-id" class="dump-id">v-0-coke</span>' in page
    assert 'src="/v1/dumps/v-0-coke/plot.png"' in page
    voided = page.split('id="recent-dumps"', 1)[1].split("</tr>", 2)[1]
    assert '<tr class="void">' in voided and "v-0-ore" in voided
    assert "void: &lt;script&gt;alert(1)&lt;/script&gt; &amp; &#34;logged twice&#34;" in voided
    assert "<script>alert" not in page
    charts = page.split('<section class="history">', 1)[1]
    assert charts.count('class="series ore ') == 0 and charts.count('<circle class="dot stock-line"') == 1


def test_the_charts_read_every_time_in_utc_whatever_offset_it_was_sent_in(client):
    times = ("2026-12-12T09:00:00+01:00", "2026-12-12T08:10:00Z", "2026-12-12T08:20:00+00:00",
             "2026-12-12T10:00:00+01:30", "2026-12-12T03:40:00-05:00")
    for body, measured_at in zip(charge_bodies("tz", 3), times):
        assert client.post("/v1/dumps", json={**body, "measured_at": measured_at}).status_code == 201
    history = client.get("/ui/live").text.split('<section class="history">', 1)[1]
    for chart in history.split("<figure>")[1:]:  # a label under every fourth dump, counted back from the last
        assert "against the time measured (or logged), UTC</figcaption>" in chart
        assert re.findall(r'<text class="tick" x="[0-9.]+" y="[0-9.]+" text-anchor="middle">([^<]*)</text>',
                          chart) == ["08:00", "08:40"]


@pytest.mark.parametrize("page", ("/ui", "/ui/live", "/docs", "/redoc"))
def test_the_pages_carry_a_policy_that_lets_them_load_from_this_host_only(logged, page):
    client, _ = logged
    headers = client.get(page).headers
    directives = dict(d.strip().split(" ", 1) for d in headers["content-security-policy"].split(";"))
    assert directives["default-src"] == "'self'" and directives["frame-ancestors"] == "'none'"
    assert not any("http" in sources or "*" in sources for sources in directives.values()), directives
    assert headers["x-content-type-options"] == "nosniff"
    if page.startswith("/ui"):
        assert set(directives) == {"default-src", "frame-ancestors", "base-uri", "form-action"}  # nothing inline


def test_the_table_gives_every_time_in_utc_and_each_gears_angle_unbroken(client):
    body = {**charge_bodies("utc", 1)[0], "measured_at": "2026-12-12T09:04:00+01:00"}
    assert client.post("/v1/dumps", json=body).status_code == 201
    live = client.get("/ui/live").text
    assert "+01:00" not in live and "measured 2026-12-12 08:04:00 UTC" in live
    assert '<td class="time">2026-12-12 08:04</td>' in live and "<th>measured (UTC)</th>" in live
    assert re.search(r'<span class="gear-angle">9: [0-9.]+</span>', live)


def test_with_every_dump_void_the_page_says_so_and_shows_no_picture(client):
    for body in charge_bodies("all-void", 1):
        assert client.post("/v1/dumps", json=body).status_code == 201
    for dump_id in ("all-void-0-ore", "all-void-0-coke"):
        assert client.post(f"/v1/dumps/{dump_id}/void", json={"reason": "a test"}).status_code == 201
    page = client.get("/ui").text
    assert "No dump charged: every dump logged is void." in page and "No dump logged yet." not in page
    assert 'data-dump-id="" ' in page and "hidden>" in page and "/plot.png" not in page


def test_the_status_says_a_fault_with_its_reason_and_an_unread_schema_as_unknown(client, monkeypatch):
    from burden.service.routes import ui

    fault = {"kind": "storage_fault", "reason": "the disk is full", "since": "2026-12-25T10:51:55+00:00"}
    ready = {"status": "not_ready", "database": "error: StorageFault", "revision": None, "head": "0002",
             "dumps_logged": 3, "fault": fault, "replay": None}
    monkeypatch.setattr(ui, "readiness", lambda request: ready)
    live = client.get("/ui/live").text
    assert '<dd id="fault" class="fault">storage fault since 2026-12-25 10:51:55 UTC: the disk is full</dd>' in live
    assert "<dt>schema</dt><dd>unknown (the database cannot be read)</dd>" in live and "code needs" not in live
