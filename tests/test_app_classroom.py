"""A small classroom on one server, as its users meet it: several browser sessions at once, a tab
closed while its roots are computed, a reload, plain GETs with no browser behind them, and URL
values beyond the server's limits (Playwright in Debian's headless Chromium)."""

from __future__ import annotations

import math
import os
import re
import time
import urllib.error
import urllib.request

import pytest

pytest.importorskip("panel")
pytest.importorskip("playwright")
pytest.importorskip("distributed")

from test_app import CHROMIUM, abs_nd, free_port, shot, start_server, stop_server, wait_readout  # noqa: E402

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed")


@pytest.fixture(scope="module")
def classroom(tmp_path_factory):
    """A server of its own, with a trace file (what each session computed) and a captured log."""
    trace = tmp_path_factory.mktemp("classroom") / "trace.txt"
    os.environ["MICRODISK_TRACE"] = str(trace)
    try:
        port = free_port()
        proc = start_server(port, "--max-n", "30")
    finally:
        del os.environ["MICRODISK_TRACE"]
    yield f"http://127.0.0.1:{port}/", trace, proc
    stop_server(proc)


def connected_sessions(trace) -> int:
    return trace.read_text().count("session connected") if trace.exists() else 0


def test_plain_gets_compute_nothing(classroom):
    url, trace, _ = classroom
    before = connected_sessions(trace)
    for i in range(5):
        with urllib.request.urlopen(f"{url}?eta2=0.00{i + 2}", timeout=30) as r:
            assert r.status == 200 and b"microdisk" in r.read()
    time.sleep(1.0)
    assert connected_sessions(trace) == before  # no page connected, so no session computed


def test_three_sessions_at_once_then_close_and_reload(classroom, browser):
    url, trace, proc = classroom
    viscosities = ["0.002", "0.004", "0.008"]
    contexts = [browser.new_context(viewport={"width": 1400, "height": 1000}) for _ in viscosities]
    pages = [c.new_page() for c in contexts]
    for page, eta in zip(pages, viscosities):
        page.goto(f"{url}?eta2={eta}")
    values = [wait_readout(page, 2, timeout=90_000) for page in pages]
    assert len(set(values)) == 3, values  # each session its own parameters
    # Omega = omega a1^2 / nu with nu = eta2/rho: ordered like the viscosities for the same mode
    assert values[0] > values[1] > values[2]
    shot(pages[0], "classroom-session-0")
    # a tab closed while a new value computes, another reloaded
    handle = pages[1].locator(".md-slider-gap_um .noUi-handle").first
    handle.focus()
    handle.press("ArrowRight")
    contexts[1].close()
    pages[2].reload()
    assert abs(wait_readout(pages[2], 2, timeout=90_000) - values[2]) < 1e-9 * values[2]
    for c in (contexts[0], contexts[2]):
        c.close()


def test_a_class_on_the_default_url_steps_together(classroom):
    """Eight sessions on the same page move the gap slider to the same values at once, so they
    share every computation and supersede each other's requests: every step reaches every page
    (light clients: Bokeh's Python client, benchmarks/light_client.py)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from light_client import LightClient, run_clients

    url, _, _ = classroom
    clients = [LightClient(url, {}, label=str(i), steps=3, timeout=90, step_timeout=30, hold_max=0)
               for i in range(8)]
    results = run_clients(clients, budget=200)
    failed = [f"{r.label}: {r.error}" for r in results if not r.ok]
    assert not failed, failed
    assert {tuple(r.step_values) for r in results} == {tuple(results[0].step_values)}
    assert len(set(results[0].step_values)) == 3


def test_url_beyond_the_limits_is_clamped_and_reported(classroom, page):
    url, _, _ = classroom
    page.goto(f"{url}?nmin=0&nmax=200&count=60&n=200&index=5")
    status = page.locator(".md-status div", has_text="limit")
    status.first.wait_for(timeout=60_000)
    text = " ".join(page.locator(".md-status div").all_inner_texts())
    assert "nmax = 200 is above this server's limit of 30" in text, text
    assert "count = 60 is above this server's limit of 6" in text, text
    wait_readout(page, 30, timeout=120_000)  # the clamped request is served
    shot(page, "classroom-limits")


def _alive(pid: str) -> bool:
    import psutil

    try:
        return psutil.Process(int(pid)).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def spare_events(trace) -> dict[str, list[str]]:
    """Per live server process (pid): its spare page's events in order, 'built' or 'handed over'.
    (An idle process whose memory has grown is replaced by a new one, app.recycle: the trace then
    holds the events of processes that have exited.)"""
    events: dict[str, list[str]] = {}
    text = trace.read_text() if trace.exists() else ""
    for m in re.finditer(r"spare page (built|handed over) \(pid (\d+)\)", text):
        events.setdefault(m.group(2), []).append(m.group(1))
    return {pid: e for pid, e in events.items() if _alive(pid)}


def wait_spares(trace, timeout: float = 60) -> dict[str, list[str]]:
    """Until every server process has a spare page ready."""
    from app.__main__ import default_procs

    deadline = time.time() + timeout
    while time.time() < deadline:
        events = spare_events(trace)
        if len(events) == default_procs() and all(e[-1] == "built" for e in events.values()):
            return events
        time.sleep(0.3)
    raise AssertionError(f"no spare page in every process: {spare_events(trace)}")


def handed_over_since(before: dict[str, list[str]], after: dict[str, list[str]]) -> int:
    """Spare pages handed over between two readings of :func:`spare_events` (by the processes
    alive at the second)."""
    return sum(e.count("handed over") - before.get(pid, []).count("handed over") for pid, e in after.items())


#: installed before a page's scripts: every readout |omega| a1^2/nu the page ever shows, in order
READOUTS_JS = """
(() => {
  const seen = window.__readouts = [];
  const find = (root) => {
    const hit = root.querySelector('.md-abs-nd');
    if (hit) return hit;
    for (const el of root.querySelectorAll('*')) {
      if (el.shadowRoot) { const h = find(el.shadowRoot); if (h) return h; }
    }
    return null;
  };
  const tick = () => {
    const el = document.body ? find(document) : null;
    const text = el ? el.textContent.trim() : '';
    if (text && seen[seen.length - 1] !== text) seen.push(text);
    if (performance.now() < 120000) requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
})();
"""


def open_fresh(browser, url: str):
    """A new browser context (a student's browser) on ``url``, recording its readouts."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    context.add_init_script(READOUTS_JS)
    page = context.new_page()
    page.goto(url)
    return context, page


def test_a_fresh_page_takes_a_spare_page_that_works_and_is_replaced(classroom, browser):
    """Each server process keeps the default page built in advance (app.spare).  A browser opening
    the default URL takes it over and uses it as its own session (its slider computes, its URL is
    written, a reload works); one opening a URL with query values takes it too, with those values
    (its readout, its sliders, never the default's root shown first); a URL of another layout builds
    its own page; and a new spare is built once the process is idle."""
    url, trace, _ = classroom
    query = "eta2=0.004&n=3&units=Hz"
    # presentation: another layout, a page of its own (the root the same URL's spare must show)
    before = wait_spares(trace)
    context, page = open_fresh(browser, f"{url}?present=1&{query}")
    reference = wait_readout(page, 3, timeout=90_000)
    assert handed_over_since(before, spare_events(trace)) == 0
    context.close()
    # query values: the spare page takes them
    before = wait_spares(trace)
    context, page = open_fresh(browser, f"{url}?{query}")
    assert wait_readout(page, 3, timeout=90_000) == reference
    assert handed_over_since(before, spare_events(trace)) == 1
    page.wait_for_timeout(500)
    seen = page.evaluate("() => window.__readouts")
    assert seen and all(float(x) == reference for x in seen), seen   # never the default's root
    handle = page.locator(".md-slider-log_eta2 .noUi-handle").first
    assert abs(float(handle.get_attribute("aria-valuenow")) - math.log10(0.004)) < 0.01
    assert page.locator(".md-units .bk-btn.bk-active").inner_text() == "Hz"
    context.close()
    # the default URL
    before = wait_spares(trace)
    context, page = open_fresh(browser, url)
    default = wait_readout(page, 2, timeout=90_000)
    assert abs(default - 0.0406665) < 1e-6   # Table 2, both fluids, n = 2
    after = spare_events(trace)
    assert handed_over_since(before, after) == 1
    taker = next(pid for pid in after
                 if after[pid].count("handed over") > before.get(pid, []).count("handed over"))
    # the taken page is a live session: a key press computes a new root and writes the URL
    handle = page.locator(".md-slider-gap_um .noUi-handle").first
    handle.focus()
    handle.press("ArrowRight")
    deadline = time.time() + 60
    while abs_nd(page) == default and time.time() < deadline:
        time.sleep(0.1)
    changed = abs_nd(page)
    assert changed != default
    page.wait_for_url(re.compile(r"[?&]a3="), timeout=30_000)
    shot(page, "classroom-spare-page")
    page.reload()   # the URL now has query values: the same root
    assert abs(wait_readout(page, 2, timeout=90_000) - changed) < 1e-9 * changed
    context.close()
    # once the process is idle again, it has a new spare (or, recycled, its successor has one)
    events = wait_spares(trace)
    assert taker not in events or events[taker].count("built") > after[taker].count("built")


def test_no_tracebacks_after_sessions_ended(classroom):
    """Bokeh discards closed sessions within ~17 s: their late results must not reach the log."""
    url, trace, proc = classroom
    time.sleep(20)
    stop_server(proc)
    log = proc.stdout.read()
    assert not re.search(r"Traceback|update failed|UnsetValueError", log), log[-3000:]


def test_server_on_an_existing_cluster(page):
    """``--scheduler ADDRESS``: the department's cluster does the work; /health reports it."""
    import json

    from solver.cluster import local_cluster

    cluster = local_cluster(1)
    port = free_port()
    proc = start_server(port, "--scheduler", cluster.scheduler_address)
    try:
        url = f"http://127.0.0.1:{port}/"
        info, deadline = {}, time.time() + 30
        while not info.get("ok") and time.time() < deadline:  # 503 until the engine has connected
            try:
                with urllib.request.urlopen(url + "health", timeout=10) as r:
                    info = json.loads(r.read())
            except urllib.error.HTTPError as exc:
                assert exc.code == 503
                time.sleep(0.5)
        assert info["ok"] and info["workers"] == 1
        assert info["engine"] == f"cluster at {cluster.scheduler_address}"
        page.goto(url + "?n=3")
        assert abs(wait_readout(page, 3, timeout=90_000) - 0.2354) < 1e-4  # Table 2, both fluids, n = 3
    finally:
        stop_server(proc)
        cluster.close()
