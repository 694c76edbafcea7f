"""The operator page in a real browser: headless Chromium against a real ``burden serve``.

Chromium renders ``/ui`` and runs its script; the tests read the DOM an operator would see. The
first saves a screenshot, ``operator-page.png`` in its ``tmp_path``, to look at. Another drives
the page over the DevTools protocol: it logs a dump while the page is open and waits for the page
to show it. ``/docs`` and ``/redoc`` must render their operations with nothing from another host.
Without Chromium they fail under CI (``.ci/run`` installs it) and skip elsewhere with a warning that
says the page was not tested.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import shutil
import sqlite3
import subprocess
import time
import warnings
from collections.abc import Callable
from html.parser import HTMLParser
from urllib.parse import urlsplit

import httpx
import pytest
import websocket

from burden.service.bench.server import running_server
from tests.service.api_bodies import dump_body
from tests.service.page_assets import loaded_urls

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run")
KEY = "browser-key"
BROWSER_TIMEOUT_S = 120
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def chromium(tmp_path) -> list[str]:
    """Chromium's command line with a fresh profile."""
    found = shutil.which("chromium")
    if found is None:
        message = "CHROMIUM NOT FOUND: the operator page was NOT tested in a browser (apt-get install -y chromium)"
        if os.environ.get("CI"):
            pytest.fail(message)
        warnings.warn(message, stacklevel=1)
        pytest.skip(message)
    return [found, *FLAGS, f"--user-data-dir={tmp_path / 'chromium-profile'}"]


SHIFT = (1.5, 1.7, 2.1, 2.6, 3.0, 2.4, 1.9, 1.6, 2.2, 2.5)
"""The stock line [m] of each dump of the log the page is shown, coke and ore in turn."""


@pytest.fixture
def served(tmp_path):
    """A ``burden serve`` with an API key and ten dumps in its log, ten minutes apart, that answers to
    the plant's name for it (:data:`HOST`) besides its loopback names."""
    with running_server(tmp_path / "server", api_key=KEY, allowed_hosts=[HOST]) as server:
        answers = [post(server, dump_body(f"shift-{i // 2 + 1}-{material}", material, line,
                                          measured_at=f"2026-12-12T{8 + i // 6:02d}:{i * 10 % 60:02d}:00Z"))
                   for i, (material, line) in enumerate(zip(("coke", "ore") * 5, SHIFT))]
        yield server, answers


def post(server, body) -> dict:
    answer = httpx.post(f"{server.url}/v1/dumps", json=body, headers={"X-API-Key": KEY}, timeout=30)
    assert answer.status_code == 201, answer.text
    return answer.json()


VOID = frozenset({"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "wbr"})


class _Texts(HTMLParser):
    """The text of the elements with an id, and of the cells of class ``corrected``."""

    def __init__(self):
        super().__init__()
        self.by_id: dict[str, str] = {}
        self.corrected: list[str] = []
        self._open: list[tuple[str | None, bool]] = []

    def handle_starttag(self, tag, attrs):
        if tag not in VOID:
            attrs = dict(attrs)
            self._open.append((attrs.get("id"), "corrected" in (attrs.get("class") or "").split()))

    def handle_startendtag(self, tag, attrs):
        """A self-closed element holds no text."""

    def handle_endtag(self, tag):
        if tag not in VOID:
            self._open.pop()

    def handle_data(self, data):
        for element_id, _corrected in self._open:
            if element_id:
                self.by_id[element_id] = self.by_id.get(element_id, "") + data
        if self._open and self._open[-1][1]:
            self.corrected.append(data.strip())


def read_dom(html: str) -> _Texts:
    texts = _Texts()
    texts.feed(html)
    return texts


def requests_to(server, path: str) -> int:
    return sum(line.get("path") == path for line in server.log_lines() if line.get("event") == "request")


def test_chromium_shows_the_latest_dump_and_every_corrected_angle(chromium, served, tmp_path):
    server, answers = served
    latest, page, plot = answers[-1], f"{server.url}/ui", f"/v1/dumps/{answers[-1]['dump_id']}/plot.png"
    live_before, plots_before = requests_to(server, "/ui/live"), requests_to(server, plot)
    # Virtual time: the page's 5 s refreshes run at once, and the browser waits for every fetch.
    dom = subprocess.run([*chromium, "--virtual-time-budget=20000", "--dump-dom", page], capture_output=True,
                         text=True, timeout=BROWSER_TIMEOUT_S, check=True).stdout
    seen = read_dom(dom)
    assert seen.by_id["latest-dump-id"] == latest["dump_id"]
    assert seen.corrected == [f"{g['corrected_angle_deg']:.2f}" for g in latest["gears"]]
    assert seen.by_id["connection"].startswith("refreshed ")  # the script fetched /ui/live and swapped it in
    # a request is logged just after its answer is sent, so the last refresh's line may still be on its way
    wait_until(lambda: requests_to(server, "/ui/live") - live_before >= 3)
    assert requests_to(server, plot) - plots_before == 1  # the refreshes did not ask for the picture again
    screenshot = tmp_path / "operator-page.png"
    subprocess.run([*chromium, "--window-size=1500,1250", "--hide-scrollbars", "--virtual-time-budget=6000",
                    f"--screenshot={screenshot}", page], capture_output=True, timeout=BROWSER_TIMEOUT_S, check=True)
    assert screenshot.read_bytes().startswith(PNG)
    print(f"screenshot of the operator page: {screenshot}")


@pytest.mark.parametrize("page, rendered", [("/docs", 'data-path="/v1/dumps/{dump_id}/plot.png"'),
                                             ("/redoc", 'id="operation/post_dump_v1_dumps_post"')])
def test_the_api_docs_render_with_nothing_from_another_host(chromium, tmp_path, page, rendered):
    with running_server(tmp_path / "server") as server:
        dom = subprocess.run([*chromium, "--virtual-time-budget=10000", "--dump-dom", f"{server.url}{page}"],
                             capture_output=True, text=True, timeout=BROWSER_TIMEOUT_S, check=True).stdout
    assert rendered in dom  # Swagger UI or ReDoc ran and drew the operations: not a white page
    loads = loaded_urls(dom)
    assert loads and all(url.startswith(("/", server.url)) for url in loads), loads


class DevTools:
    """One page of a Chromium driven over the DevTools protocol (a websocket of JSON messages)."""

    def __init__(self, url: str):
        self.socket = websocket.create_connection(url, timeout=BROWSER_TIMEOUT_S, suppress_origin=True)
        self.ids = itertools.count(1)
        self.events: list[dict] = []
        """The events (``Network.requestWillBeSent``...) the browser sent while calls were answered."""

    def call(self, method: str, **params) -> dict:
        sent = next(self.ids)
        self.socket.send(json.dumps({"id": sent, "method": method, "params": params}))
        while True:
            message = json.loads(self.socket.recv())
            if message.get("id") == sent:
                assert "error" not in message, message
                return message["result"]
            if "method" in message:
                self.events.append(message)

    def events_so_far(self) -> list[dict]:
        """Every event the browser has sent so far (a call reads those sent before its answer)."""
        self.evaluate("0")
        return self.events

    def evaluate(self, expression: str):
        return self.call("Runtime.evaluate", expression=expression, returnByValue=True)["result"].get("value")


@contextlib.contextmanager
def devtools_page(chromium: list[str], profile_dir) -> DevTools:
    browser = subprocess.Popen([*chromium, "--remote-debugging-port=0", "about:blank"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port_file = profile_dir / "DevToolsActivePort"
        wait_until(lambda: port_file.exists() and port_file.read_text().count("\n") >= 1)
        port = int(port_file.read_text().split()[0])
        targets = httpx.get(f"http://127.0.0.1:{port}/json/list", timeout=10).json()
        page = DevTools(next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page"))
        try:
            yield page
        finally:
            page.socket.close()
    finally:
        browser.kill()
        browser.wait()


def wait_until(condition: Callable[[], bool], timeout: float = 60.0):
    """Poll ``condition`` until it holds; fail after ``timeout`` seconds (a bound, not a timing)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "the condition did not hold in time"
        time.sleep(0.1)


def test_an_open_page_follows_a_new_dump_and_loads_its_picture_once(chromium, served, tmp_path):
    server, answers = served
    first = answers[-1]["dump_id"]
    with devtools_page(chromium, tmp_path / "chromium-profile") as page:
        page.call("Page.navigate", url=f"{server.url}/ui")
        shown = "document.getElementById('latest-dump-id')?.textContent"
        picture = "document.getElementById('profile')"
        loaded = f"{picture}.complete && {picture}.naturalWidth > 0"
        wait_until(lambda: page.evaluate(shown) == first)
        wait_until(lambda: page.evaluate(loaded))  # else the new dump's picture may replace it while it loads
        new = post(server, dump_body("shift-6-coke", "coke", 2.4))
        wait_until(lambda: page.evaluate(f"{picture}.dataset.dumpId") == new["dump_id"])
        wait_until(lambda: page.evaluate(loaded))
        # The picture opens at full size (a phone shows it a third as wide), the new one too.
        link = page.evaluate("document.getElementById('profile-link').getAttribute('href')")
        corrected = page.evaluate("[...document.querySelectorAll('#latest-gears td.corrected')]"
                                  ".map(c => c.textContent)")
        assert page.evaluate(shown) == new["dump_id"]
    server.stop()  # a request is logged after its answer is sent: once stopped, the log is complete
    assert corrected == [f"{g['corrected_angle_deg']:.2f}" for g in new["gears"]]
    assert link == f"/v1/dumps/{new['dump_id']}/plot.png"
    assert requests_to(server, f"/v1/dumps/{first}/plot.png") == 1
    assert requests_to(server, f"/v1/dumps/{new['dump_id']}/plot.png") == 1


WARNED = [{"gear": 9, "angle_deg": 49.5, "rings": 3}, {"gear": 8, "angle_deg": 46, "rings": 3},
          {"gear": 1, "angle_deg": 5, "rings": 2}]
"""Ore gears that a 0.1 m stock line holds at the tilt limit with k extrapolated, and one that falls on the axis:
the widest notes the latest dump's table has."""
OVERFLOW = "document.documentElement.scrollWidth - document.documentElement.clientWidth"
TABLES_FIT = ("[...document.querySelectorAll('table')].every(t => t.getBoundingClientRect().right <= "
              "t.closest('section').getBoundingClientRect().right) && "
              "[...document.querySelectorAll('.scroll')].every(box => box.scrollWidth <= box.clientWidth)")


@pytest.mark.parametrize("width", [390, 1280])
def test_the_page_fits_a_narrow_and_a_wide_window(chromium, served, tmp_path, width):
    server, _ = served
    warned = post(server, dump_body("shift-6-ore", "ore", 0.1, matrix=WARNED))
    assert any(g["status"] == "at_tilt_limit" for g in warned["gears"])
    with devtools_page(chromium, tmp_path / "chromium-profile") as page:
        page.call("Emulation.setDeviceMetricsOverride", width=width, height=900, deviceScaleFactor=1, mobile=False)
        page.call("Page.navigate", url=f"{server.url}/ui")
        wait_until(lambda: page.evaluate("document.getElementById('latest-dump-id')?.textContent") == "shift-6-ore")
        wait_until(lambda: page.evaluate("document.readyState") == "complete")  # the stylesheet applied, too
        assert page.evaluate(OVERFLOW) <= 0  # nothing runs off the side of the window
        if width >= 1280:
            assert page.evaluate(TABLES_FIT)  # and on a wide one no table needs scrolling in its card


HOST = "burden-l2"
"""A plant's name for the server, mapped to 127.0.0.1 in the browser: Swagger UI treats localhost apart."""


def requests_of(events: list[dict]) -> dict[str, tuple[str, str | None]]:
    """Each request a page made, by id: its URL, and why it failed (``"csp"``: the browser refused to
    send it), ``None`` while it has not failed."""
    sent = {e["params"]["requestId"]: e["params"]["request"]["url"] for e in events
            if e["method"] == "Network.requestWillBeSent"}
    failed = {e["params"]["requestId"]: e["params"].get("blockedReason") or e["params"]["errorText"] for e in events
              if e["method"] == "Network.loadingFailed"}
    return {request: (url, failed.get(request)) for request, url in sent.items()}


def settled(events: list[dict]) -> bool:
    """Whether every HTTP request of the page has finished or failed (a worker's ``blob:`` is its own target's)."""
    ended = {e["params"]["requestId"] for e in events if e["method"] in ("Network.loadingFinished",
                                                                          "Network.loadingFailed")}
    return all(request in ended for request, (url, _) in requests_of(events).items() if url.startswith("http"))


@pytest.mark.parametrize("path, rendered", [("/ui", "#latest-dump-id"),
                                             ("/docs", '[data-path="/v1/dumps/{dump_id}/plot.png"]'),
                                             ("/redoc", '[id="operation/post_dump_v1_dumps_post"]')])
def test_no_page_sends_a_request_to_another_host(chromium, served, tmp_path, path, rendered):
    server, _ = served
    browser = [*chromium, f"--host-resolver-rules=MAP {HOST} 127.0.0.1"]
    with devtools_page(browser, tmp_path / "chromium-profile") as page:
        page.call("Network.enable")
        page.call("Page.navigate", url=f"http://{HOST}:{urlsplit(server.url).port}{path}")
        wait_until(lambda: page.evaluate(f"document.querySelector({json.dumps(rendered)}) !== null"))
        wait_until(lambda: settled(page.events_so_far()))
    foreign = [(url, why) for url, why in requests_of(page.events).values()
               if urlsplit(url).hostname not in (HOST, None)]
    assert all(why == "csp" for _, why in foreign), foreign  # refused by the page's policy: never sent


def test_a_page_under_a_rebound_name_gets_the_refusal_not_the_log(chromium, tmp_path):
    """DNS rebinding: another site's name made to resolve to the server. A service on 127.0.0.1 answers to
    its loopback names only, so the browser gets the 400, not the page with the log."""
    browser = [*chromium, "--host-resolver-rules=MAP rebound.example 127.0.0.1"]
    with running_server(tmp_path / "server") as server:
        page = f"http://rebound.example:{urlsplit(server.url).port}/ui"
        shown = subprocess.run([*browser, "--dump-dom", page], capture_output=True, text=True,
                               timeout=BROWSER_TIMEOUT_S, check=True).stdout
    assert "host_not_allowed" in shown and "BURDEN_ALLOWED_HOSTS" in shown
    assert "latest-dump-id" not in shown


def test_an_open_page_says_the_log_is_damaged_not_that_the_service_is_unreachable(chromium, served, tmp_path):
    server, answers = served
    with devtools_page(chromium, tmp_path / "chromium-profile") as page:
        page.call("Page.navigate", url=f"{server.url}/ui")
        wait_until(lambda: page.evaluate("document.getElementById('latest-dump-id')?.textContent")
                   == answers[-1]["dump_id"])
        with contextlib.closing(sqlite3.connect(server.db_path, timeout=30)) as log:
            log.execute("UPDATE dumps SET answer_json = '{damaged' WHERE dump_id = ?", (answers[-1]["dump_id"],))
            log.commit()
        said = "document.getElementById('connection').textContent"
        wait_until(lambda: "HTTP 503: the dump log's file is damaged" in page.evaluate(said))
        assert "unreachable" not in page.evaluate(said)
        assert page.evaluate("document.getElementById('connection').classList.contains('down')")
        assert page.evaluate("document.getElementById('readiness').textContent") == "unknown"  # no longer "ready"


def test_an_open_page_drops_the_picture_once_every_dump_is_void(chromium, served, tmp_path):
    server, answers = served
    with devtools_page(chromium, tmp_path / "chromium-profile") as page:
        page.call("Page.navigate", url=f"{server.url}/ui")
        picture = "document.getElementById('profile')"
        wait_until(lambda: page.evaluate(f"{picture}.dataset.dumpId") == answers[-1]["dump_id"])
        for answer in answers:
            voided = httpx.post(f"{server.url}/v1/dumps/{answer['dump_id']}/void", json={"reason": "a test"},
                                headers={"X-API-Key": KEY}, timeout=30)
            assert voided.status_code == 201, voided.text
        said = "document.querySelector('.latest .empty')?.textContent"
        wait_until(lambda: page.evaluate(said) == "No dump charged: every dump logged is void.")
        wait_until(lambda: page.evaluate(f"{picture}.hidden && !{picture}.hasAttribute('src')"))
        assert page.evaluate("!document.getElementById('profile-link').hasAttribute('href')")
        assert page.evaluate("document.getElementById('profile-hint').hidden")


def test_without_javascript_the_page_reloads_itself_and_follows_a_new_dump(chromium, served, tmp_path):
    server, answers = served
    with devtools_page(chromium, tmp_path / "chromium-profile") as page:
        page.call("Emulation.setScriptExecutionDisabled", value=True)
        page.call("Page.navigate", url=f"{server.url}/ui")
        shown = "document.getElementById('latest-dump-id')?.textContent"
        wait_until(lambda: page.evaluate(shown) == answers[-1]["dump_id"])
        new = post(server, dump_body("shift-6-coke", "coke", 2.4))
        wait_until(lambda: page.evaluate(shown) == new["dump_id"])
        assert page.evaluate("document.getElementById('profile').getAttribute('src')") == (
            f"/v1/dumps/{new['dump_id']}/plot.png")
