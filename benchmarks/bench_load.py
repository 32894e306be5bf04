"""Load benchmark of the explorer server: many sessions at once, memory, errors.

    python benchmarks/bench_load.py [--scenario browsers|light|light-distinct|gets|long ...]
        [--browsers 10] [--light 30] [--settle 60] [--server-arg=--no-3d ...] [--json FILE]

Starts ``python -m app --port P`` on a free loopback port (``start_server`` of tests/test_app.py; a
fresh server per scenario unless ``--reuse-server``; extra server flags with ``--server-arg=FLAG``,
``--trace`` sets MICRODISK_TRACE=1 for it) and runs the scenarios (default: all, in this order):

- ``browsers``: N Playwright browser contexts in one Debian headless Chromium, each opening the page
  with its own ``?eta2=`` (so every session has to compute); the time from the start until each page
  shows its readout (``.md-readout .md-abs-nd``, in Panel's shadow DOM), then in every page at once
  ``--steps`` gap-slider steps by the keyboard (focus the handle, ArrowRight): step -> new readout
  value, timed in the page (``performance.now()`` from just before the key press to the DOM holding
  the new value: MutationObserver on the readout's shadow root, requestAnimationFrame and a 25 ms
  timer, whichever sees it first);
- ``light``: N light clients (benchmarks/light_client.py: Bokeh's websocket protocol read as
  JSON, no models built, DocumentReady sent like BokehJS), all on the default URL (the classroom
  case), each in its own thread: time to readout and step latency (value, then value_throttled, as
  a key press sends them), timed in this process when the message that changes the readout has
  been read;
  ``light-distinct``: the same with a different ``?eta2=`` per client (with ``--light 10``, the
  stand-in for the browsers scenario when ten Chromium pages saturate the 2 cores themselves);
- ``gets``: one real page on an idle server (baseline), then ``--gets`` concurrent plain HTTP GETs
  of the page (urllib; each creates a server session that no browser connects to), then one real page
  (after the GET responses, or ``--gets-mode overlap``: while they are being served); the two pages
  have different ``?eta2=`` values so neither finds the other's roots in the cache;
- ``long``: one page, ``--long-steps`` keyboard steps (ArrowRight/ArrowLeft alternating, or
  ``--long-pattern sweep``: right then back left), server RSS once the page is ready and quiet, and
  after the steps.

For every scenario: the server's RSS (psutil; the server processes, ``python -m app`` and its
forked page-serving copies with ``--procs`` > 1, and separately the sum over all its other
descendant processes: Dask's workers, multiprocessing's helpers) before, the peak
during (sampled every 0.5 s), after the pages or clients have closed, and ``--settle`` s later; the
number of 'Traceback' and 'update failed' lines in the server's output (captured to
``--log-dir``/<scenario>-server.log; ``--count TEXT`` counts other lines too, e.g. a trace line that
says an onload callback ran, with ``--trace``).  A session that does not show its readout within
``--timeout`` s, or whose step shows no new value within ``--step-timeout`` s, counts as failed;
every wait is bounded.  Ends with one summary table (and ``--json FILE``) with the targets beside
the results:

- browsers, N=10 distinct: all ready <= 10 s, step p95 <= 1 s;
- light, N=30 default URL: all ready <= 15 s, step p95 <= 2 s;
- gets: 20 GETs delay a real page's first readout by <= 1 s;
- every scenario: 0 tracebacks, RSS (server + workers) within 10 % of its start 60 s after close;
- long, 200 steps: RSS growth <= 20 MB.

Everything runs on 127.0.0.1; the light clients' CPU time (this process) and the server's are
printed too, since both share the machine's cores."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import threading
import time
import traceback
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import psutil  # noqa: E402
from conftest import CHROMIUM_ARGS as ARGS  # noqa: E402
from test_app import CHROMIUM, ROOT, free_port, start_server, stop_server  # noqa: E402

VIEWPORT = {"width": 1500, "height": 1100}
SCENARIOS = ("browsers", "light", "light-distinct", "gets", "long")
MB = 1024 * 1024
READOUT = ".md-readout .md-abs-nd"
HANDLE = ".md-slider-gap_um .noUi-handle"

# Installs window.__mdl: when the readout's |ω| a1²/ν first differs from its value at installation.
WATCH_JS = """
(limit) => {
  const find = (root) => {                // depth-first through nested shadow roots
    const hit = root.querySelector('.md-readout');
    if (hit) return hit;
    for (const el of root.querySelectorAll('*')) {
      if (el.shadowRoot) { const h = find(el.shadowRoot); if (h) return h; }
    }
    return null;
  };
  let host = window.__mdlHost;
  if (!host || !host.isConnected) host = window.__mdlHost = find(document);
  const value = () => {
    if (!host || !host.isConnected) host = window.__mdlHost = find(document);
    if (!host) return null;
    const el = (host.shadowRoot || host).querySelector('.md-abs-nd');
    return el ? el.textContent.trim() : null;
  };
  const w = {t0: performance.now(), before: value(), readout: null, value: null, hidden: document.hidden};
  window.__mdl = w;
  let obs = null, iv = null;
  const check = () => {
    if (w.readout !== null) return true;
    const v = value();
    if (v && v !== w.before) { w.readout = performance.now() - w.t0; w.value = v; }
    const over = w.readout !== null || performance.now() - w.t0 > limit;
    if (over) { if (obs) obs.disconnect(); if (iv) clearInterval(iv); }
    return over;
  };
  if (host && host.shadowRoot) {
    obs = new MutationObserver(check);
    obs.observe(host.shadowRoot, {subtree: true, childList: true, characterData: true});
  }
  iv = setInterval(check, 25);
  const tick = () => { if (!check()) requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
}
"""


# ---- statistics and tables --------------------------------------------------------------------------
def pct(xs: list[float], q: float) -> float | None:
    """Percentile ``q`` (0-100) by linear interpolation; None for no data."""
    if not xs:
        return None
    s = sorted(xs)
    k = (len(s) - 1) * q / 100
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def fmt(v: float | None, digits: int = 0) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    line = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    return "\n".join([line(headers), line(["-" * w for w in widths]), *(line(r) for r in rows)])


def first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"[:160]


# ---- the server -----------------------------------------------------------------------------------
class ServerLog(threading.Thread):
    """Copies the server's output (stdout + stderr) to a file and counts the error lines."""

    PATTERNS = {"tracebacks": "Traceback", "update_failed": "update failed", "job_failed": "job failed"}

    def __init__(self, stream, path: Path, extra: list[str] | None = None) -> None:
        super().__init__(daemon=True, name="server-log")
        self.stream, self.path = stream, path
        self.patterns = {**self.PATTERNS, **{p: p for p in extra or []}}
        self.counts = dict.fromkeys(self.patterns, 0)
        self.lines = 0

    def run(self) -> None:
        with open(self.path, "w") as f:
            for line in iter(self.stream.readline, ""):
                f.write(line)
                f.flush()
                self.lines += 1
                for k, pat in self.patterns.items():
                    if pat in line:
                        self.counts[k] += 1

    def snapshot(self) -> dict[str, int]:
        return dict(self.counts)


class Server:
    """``python -m app --port P`` (plus the extra flags), its output, RSS and CPU time."""

    def __init__(self, extra: list[str], log_path: Path, trace: bool, count: list[str] | None = None) -> None:
        if trace:
            os.environ["MICRODISK_TRACE"] = "1"
        self.port = free_port()
        self.extra = extra
        t0 = time.perf_counter()
        self.proc = start_server(self.port, *extra)
        self.start_s = time.perf_counter() - t0
        self.ps = psutil.Process(self.proc.pid)
        self.log = ServerLog(self.proc.stdout, log_path, count)
        self.log.start()
        self.log_path = log_path

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def _children(self) -> list[psutil.Process]:
        try:
            return self.ps.children(recursive=True)
        except psutil.Error:
            return []

    def rss(self) -> tuple[float, float]:
        """Resident set size in MB of (the server processes: ``python -m app`` and, with
        ``--procs`` > 1, its forked copies that serve the pages; every other descendant: Dask's
        workers, multiprocessing's helpers)."""
        try:
            own = self.ps.memory_info().rss / MB
        except psutil.Error:
            own = 0.0
        kids = 0.0
        for c in self._children():
            try:
                mb = c.memory_info().rss / MB
                if c.cmdline()[1:3] == ["-m", "app"]:
                    own += mb
                else:
                    kids += mb
            except psutil.Error:
                pass
        return own, kids

    def cpu(self) -> float:
        """CPU seconds (user + system) of the server and its live children."""
        total = 0.0
        for p in [self.ps, *self._children()]:
            try:
                t = p.cpu_times()
                total += t.user + t.system
            except psutil.Error:
                pass
        return total

    def stop(self) -> None:
        # the server first (it shuts its own workers down), then whatever of its tree outlived it
        kids = self._children()
        stop_server(self.proc)
        for c in kids:
            try:
                if c.is_running():
                    c.terminate()
            except psutil.Error:
                pass
        psutil.wait_procs(kids, timeout=10)
        self.log.join(5)


class RssMonitor(threading.Thread):
    """Samples the server's RSS every ``interval`` s; peaks since :meth:`reset`."""

    def __init__(self, server: Server, interval: float = 0.5) -> None:
        super().__init__(daemon=True, name="rss-monitor")
        self.server, self.interval = server, interval
        self.peak_own = self.peak_kids = self.peak_total = 0.0
        self.samples = 0
        self._halt = threading.Event()
        self._lock = threading.Lock()

    def reset(self) -> None:
        own, kids = self.server.rss()
        with self._lock:
            self.peak_own, self.peak_kids, self.peak_total, self.samples = own, kids, own + kids, 1

    def run(self) -> None:
        while not self._halt.wait(self.interval):
            own, kids = self.server.rss()
            with self._lock:
                self.peak_own = max(self.peak_own, own)
                self.peak_kids = max(self.peak_kids, kids)
                self.peak_total = max(self.peak_total, own + kids)
                self.samples += 1

    def peaks(self) -> tuple[float, float, float, int]:
        with self._lock:
            return self.peak_own, self.peak_kids, self.peak_total, self.samples

    def stop(self) -> None:
        self._halt.set()
        if self.is_alive():
            self.join(2)


# ---- results --------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """What a scenario measured (the wrapper adds memory, errors and CPU)."""

    sessions: int
    ok: int
    ready_s: list[float] = field(default_factory=list)  # per successful session, from the common start
    steps_ms: list[float] = field(default_factory=list)  # every successful step of every session
    failures: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def all_ready_s(self) -> float | None:
        return max(self.ready_s) if self.ready_s else None


def distinct_args(base: float, i: int) -> dict[str, str]:
    return {"eta2": f"{base + 1e-5 * (i + 1):.5f}"}


def with_query(url: str, args: dict[str, str]) -> str:
    from urllib.parse import urlencode

    return url + ("?" + urlencode(args) if args else "")


# ---- browser sessions -------------------------------------------------------------------------------
def new_rec(url: str, label: str = "") -> dict[str, Any]:
    """One browser session's record (filled in as it goes, so a cancelled session keeps its data)."""
    return {"label": label, "url": url, "ok": False, "ready_s": None, "steps_ms": [], "values": [],
            "error": None}


async def _launch(p):
    return await p.chromium.launch(executable_path=CHROMIUM, args=ARGS)


async def _open(browser, url: str, t0: float, timeout: float, rec: dict) -> Any:
    """A new context and page at ``url``; records the time from ``t0`` to the readout in ``rec``."""
    ctx = await browser.new_context(viewport=VIEWPORT)
    rec["ctx"] = ctx
    page = await ctx.new_page()
    rec["page"] = page
    await page.goto(url, timeout=timeout * 1e3)
    remaining = t0 + timeout - time.perf_counter()
    if remaining <= 0:
        raise TimeoutError(f"no readout within {timeout:g} s")
    await page.locator(READOUT).first.wait_for(timeout=remaining * 1e3)
    rec["ready_s"] = time.perf_counter() - t0
    rec["value"] = (await page.locator(READOUT).first.inner_text()).strip()
    return page


async def _step(page, key: str, step_timeout: float) -> tuple[float, str]:
    """One keyboard step of the gap slider; the page's time from key press to new readout (ms)."""
    handle = page.locator(HANDLE).first
    await handle.focus()
    await page.evaluate(WATCH_JS, step_timeout * 1e3)
    await handle.press(key)
    await page.wait_for_function(
        "() => window.__mdl.readout !== null", timeout=step_timeout * 1e3 + 1000, polling=100
    )
    w = await page.evaluate("() => window.__mdl")
    return w["readout"], w["value"]


async def _browser_session(browser, url: str, t0: float, a, rec: dict) -> None:
    try:
        page = await _open(browser, url, t0, a.timeout, rec)
        for _ in range(a.steps):
            await asyncio.sleep(a.pause)
            ms, value = await _step(page, "ArrowRight", a.step_timeout)
            rec["steps_ms"].append(ms)
            rec["values"].append(value)
        rec["ok"] = True
    except Exception as exc:  # noqa: BLE001 - one failed session, the others go on
        rec["error"] = first_line(exc)


async def _close_all(recs: list[dict]) -> None:
    for rec in recs:
        ctx = rec.pop("ctx", None)
        rec.pop("page", None)
        if ctx is not None:
            try:
                await asyncio.wait_for(ctx.close(), 30)
            except Exception:  # noqa: BLE001
                pass


def _budget(a, steps: int, pause: float) -> float:
    return a.timeout + steps * (pause + a.step_timeout + 2) + 60


def scenario_browsers(server: Server, a) -> Outcome:
    from playwright.async_api import async_playwright

    urls = [with_query(server.url, distinct_args(0.0020, i)) for i in range(a.browsers)]
    recs = [new_rec(u) for u in urls]

    async def run() -> dict:
        async with async_playwright() as p:
            browser = await _launch(p)
            try:
                t0 = time.perf_counter()
                tasks = [asyncio.ensure_future(_browser_session(browser, r["url"], t0, a, r)) for r in recs]
                _, pending = await asyncio.wait(tasks, timeout=_budget(a, a.steps, a.pause))
                for t in pending:
                    t.cancel()
                for r in recs:
                    if not r["ok"] and r["error"] is None:
                        r["error"] = "scenario budget exceeded"
                open_rss = server.rss()
                await _close_all(recs)
            finally:
                await browser.close()
        return {"rss_all_open_mb": open_rss}

    extra = asyncio.run(run())
    return _outcome_from_recs(recs, extra)


def _outcome_from_recs(recs: list[dict], extra: dict) -> Outcome:
    out = Outcome(sessions=len(recs), ok=sum(r["ok"] for r in recs), extra=extra)
    for r in recs:
        if r["ready_s"] is not None:
            out.ready_s.append(r["ready_s"])
        out.steps_ms += r["steps_ms"]
        if not r["ok"]:
            out.failures.append(f"{r.get('label') or r['url']}: {r['error']}")
    out.extra["sessions"] = [{k: v for k, v in r.items() if k not in ("ctx", "page")} for r in recs]
    return out


# ---- light clients --------------------------------------------------------------------------------
def scenario_light(server: Server, a, distinct: bool) -> Outcome:
    from light_client import LightClient, run_clients

    release = threading.Event()
    t0 = time.perf_counter()
    clients = [
        LightClient(server.url, distinct_args(0.0040, i) if distinct else {}, label=str(i), steps=a.steps,
                    pause=a.pause, timeout=a.timeout, step_timeout=a.step_timeout, release=release,
                    hold_max=_budget(a, a.steps, a.pause), start_at=t0)
        for i in range(a.light)
    ]
    me = psutil.Process()
    cpu0 = sum(me.cpu_times()[:2])
    open_rss: list[tuple[float, float]] = []
    results = run_clients(clients, _budget(a, a.steps, a.pause), release,
                          on_all_done=lambda: open_rss.append(server.rss()))
    cpu = sum(me.cpu_times()[:2]) - cpu0
    out = Outcome(sessions=len(results), ok=sum(r.ok for r in results))
    for r in results:
        if r.t_ready is not None:
            out.ready_s.append(r.t_ready - t0)
        out.steps_ms += [1e3 * s for s in r.steps_s]
        if not r.ok:
            out.failures.append(f"client {r.label} {r.args or ''}: {r.error}")
        for e in r.server_errors[:3]:
            out.failures.append(f"client {r.label}: server said {e}")
    pulls = [r.t_pulled - t0 for r in results if r.t_pulled is not None]
    out.extra = {
        "client_cpu_s": cpu,
        "rss_all_open_mb": open_rss[0] if open_rss else None,
        "pull_s_p50": pct(pulls, 50),
        "pull_s_max": max(pulls) if pulls else None,
        "sessions": [r.to_dict() for r in results],
    }
    out.notes.append(
        f"document pulled after p50 {fmt(pct(pulls, 50), 2)} s, max {fmt(out.extra['pull_s_max'], 2)} s; "
        f"light clients used {cpu:.1f} CPU s in this process"
    )
    return out


# ---- plain GETs -----------------------------------------------------------------------------------
def _get(url: str, timeout: float) -> tuple[float | None, str | None]:
    t0 = time.perf_counter()
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            r.read()
            if r.status != 200:
                return None, f"HTTP {r.status}"
        return time.perf_counter() - t0, None
    except Exception as exc:  # noqa: BLE001
        return None, first_line(exc)


def _flood(urls: list[str], timeout: float) -> list[tuple[float | None, str | None]]:
    res: list[tuple[float | None, str | None]] = [(None, "not run")] * len(urls)

    def one(i: int) -> None:
        res[i] = _get(urls[i], timeout)

    threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(len(urls))]
    for t in threads:
        t.start()
    deadline = time.perf_counter() + timeout + 5
    for t in threads:
        t.join(max(0.0, deadline - time.perf_counter()))
    return res


def scenario_gets(server: Server, a) -> Outcome:
    from playwright.async_api import async_playwright

    get_urls = [
        with_query(server.url, distinct_args(0.0061, i) if a.gets_distinct else {}) for i in range(a.gets)
    ]
    base_url = with_query(server.url, {"eta2": "0.00600"})
    flood_url = with_query(server.url, {"eta2": "0.00601"})
    recs = [new_rec(base_url, "baseline"), new_rec(flood_url, f"after {a.gets} GETs")]
    gets: list[tuple[float | None, str | None]] = []

    async def page(rec: dict, browser) -> None:
        t0 = time.perf_counter()
        try:
            await _open(browser, rec["url"], t0, a.timeout, rec)
            rec["ok"] = True
        except Exception as exc:  # noqa: BLE001
            rec["error"] = first_line(exc)
        await _close_all([rec])

    async def run() -> None:
        async with async_playwright() as p:
            browser = await _launch(p)
            try:
                await page(recs[0], browser)
                await asyncio.sleep(a.quiet)  # the baseline session's background work
                flood = asyncio.ensure_future(asyncio.to_thread(_flood, get_urls, a.timeout))
                if a.gets_mode == "overlap":
                    await asyncio.sleep(0.2)
                else:
                    await flood
                await page(recs[1], browser)
                gets.extend(await flood)
            finally:
                await browser.close()

    asyncio.run(run())
    out = _outcome_from_recs(recs, {})
    out.ready_s = [recs[1]["ready_s"]] if recs[1]["ready_s"] is not None else []
    lat = [t for t, _ in gets if t is not None]
    errors = [e for _, e in gets if e is not None]
    base, flooded = recs[0]["ready_s"], recs[1]["ready_s"]
    delay = flooded - base if base is not None and flooded is not None else None
    out.sessions, out.ok = len(gets) + 2, len(lat) + sum(r["ok"] for r in recs)
    out.failures += [f"GET: {e}" for e in errors[:5]]
    out.extra.update(baseline_ready_s=base, flood_ready_s=flooded, delay_s=delay, gets=len(gets),
                     gets_ok=len(lat), get_s_p50=pct(lat, 50), get_s_max=max(lat) if lat else None,
                     mode=a.gets_mode, distinct=a.gets_distinct)
    out.notes.append(
        f"page alone: readout after {fmt(base, 2)} s; after {a.gets} GETs ({a.gets_mode}"
        f"{', distinct URLs' if a.gets_distinct else ', default URL'}): {fmt(flooded, 2)} s "
        f"(delay {fmt(delay, 2)} s); GET response p50 {fmt(pct(lat, 50), 2)} s, "
        f"max {fmt(max(lat) if lat else None, 2)} s, {len(errors)} failed"
    )
    return out


# ---- one long session -----------------------------------------------------------------------------
def scenario_long(server: Server, a) -> Outcome:
    from playwright.async_api import async_playwright

    rec = new_rec(server.url, "long")
    info: dict[str, Any] = {"failed_steps": 0}

    def key(k: int) -> str:
        if a.long_pattern == "alternate":
            return "ArrowRight" if k % 2 == 0 else "ArrowLeft"
        return "ArrowRight" if k < a.long_steps // 2 else "ArrowLeft"

    async def run() -> None:
        async with async_playwright() as p:
            browser = await _launch(p)
            try:
                t0 = time.perf_counter()
                pg = await _open(browser, rec["url"], t0, a.timeout, rec)
                await asyncio.sleep(a.quiet)
                info["rss_steps_before_mb"] = server.rss()
                deadline = time.perf_counter() + a.long_budget
                consecutive = 0
                for k in range(a.long_steps):
                    if time.perf_counter() > deadline:
                        info["stopped"] = f"budget of {a.long_budget:g} s reached after {k} steps"
                        break
                    try:
                        ms, value = await _step(pg, key(k), a.step_timeout)
                        rec["steps_ms"].append(ms)
                        rec["values"].append(value)
                        consecutive = 0
                    except Exception as exc:  # noqa: BLE001
                        info["failed_steps"] += 1
                        info.setdefault("step_errors", []).append(f"step {k + 1}: {first_line(exc)}")
                        consecutive += 1
                        if consecutive >= 3:
                            info["stopped"] = f"3 steps in a row failed (step {k + 1})"
                            break
                    await asyncio.sleep(a.long_pause)
                await asyncio.sleep(a.quiet)
                info["rss_steps_after_mb"] = server.rss()
                rec["ok"] = info["failed_steps"] == 0 and "stopped" not in info
                if not rec["ok"]:
                    rec["error"] = info.get("stopped") or f"{info['failed_steps']} steps failed"
            except Exception as exc:  # noqa: BLE001
                rec["error"] = first_line(exc)
            finally:
                await _close_all([rec])
                await browser.close()

    asyncio.run(run())
    out = _outcome_from_recs([rec], info)
    b, e = info.get("rss_steps_before_mb"), info.get("rss_steps_after_mb")
    if b and e:
        info["rss_growth_mb"] = (e[0] + e[1]) - (b[0] + b[1])
        out.notes.append(
            f"{len(rec['steps_ms'])} steps ({a.long_pattern}): RSS server+workers {b[0] + b[1]:.0f} MB "
            f"when the page was ready -> {e[0] + e[1]:.0f} MB after the steps "
            f"({info['rss_growth_mb']:+.1f} MB); distinct values shown: {len(set(rec['values']))}"
        )
    out.failures += info.get("step_errors", [])[:5]
    return out


# ---- the runner -----------------------------------------------------------------------------------
@dataclass
class Row:
    name: str
    outcome: Outcome
    rss_before: tuple[float, float]
    rss_peak: tuple[float, float, float]
    rss_after: tuple[float, float]
    rss_settled: tuple[float, float]
    settle_s: float
    errors: dict[str, int]
    server_cpu_s: float
    wall_s: float
    log: str
    checks: list[tuple[str, bool | None, str]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        o = self.outcome
        return {
            "scenario": self.name,
            "sessions": o.sessions,
            "ok": o.ok,
            "all_ready_s": o.all_ready_s,
            "ready_s_p50": pct(o.ready_s, 50),
            "step_ms_p50": pct(o.steps_ms, 50),
            "step_ms_p95": pct(o.steps_ms, 95),
            "step_ms_max": max(o.steps_ms) if o.steps_ms else None,
            "steps": len(o.steps_ms),
            "rss_mb": {
                "server": {"before": self.rss_before[0], "peak": self.rss_peak[0], "after": self.rss_after[0],
                           "settled": self.rss_settled[0]},
                "workers": {"before": self.rss_before[1], "peak": self.rss_peak[1],
                            "after": self.rss_after[1], "settled": self.rss_settled[1]},
                "total_peak": self.rss_peak[2],
            },
            "settle_s": self.settle_s,
            "server_errors": self.errors,
            "server_cpu_s": self.server_cpu_s,
            "wall_s": self.wall_s,
            "failures": o.failures,
            "notes": o.notes,
            "targets": [{"target": t, "met": m, "value": v} for t, m, v in self.checks],
            "server_log": self.log,
            "extra": o.extra,
        }


def run_scenario(name: str, a, shared: Server | None) -> Row:
    log_path = Path(a.log_dir) / f"{name}-server.log"
    server = shared or Server(a.server_arg, log_path, a.trace, a.count)
    print(f"\n== {name} (server {server.url}, log {server.log_path})", flush=True)
    mon = RssMonitor(server)
    try:
        if shared is None:
            time.sleep(a.idle)  # start-up work (cache warm-up) done
        before = server.rss()
        errors0 = server.log.snapshot()
        cpu0 = server.cpu()
        mon.reset()
        mon.start()
        t0 = time.perf_counter()
        try:
            if name == "browsers":
                out = scenario_browsers(server, a)
            elif name == "light":
                out = scenario_light(server, a, distinct=False)
            elif name == "light-distinct":
                out = scenario_light(server, a, distinct=True)
            elif name == "gets":
                out = scenario_gets(server, a)
            else:
                out = scenario_long(server, a)
        except Exception as exc:  # noqa: BLE001 - the benchmark itself failed: reported, next scenario
            traceback.print_exc()
            out = Outcome(sessions=0, ok=0, failures=[f"scenario crashed: {first_line(exc)}"])
        wall = time.perf_counter() - t0
        own, kids, total, _ = mon.peaks()
        mon.stop()
        after = server.rss()
        cpu = server.cpu() - cpu0
        if a.settle > 0:
            print(f"   settling {a.settle:g} s ...", flush=True)
        end = time.perf_counter() + a.settle
        while time.perf_counter() < end:
            time.sleep(min(1.0, max(0.0, end - time.perf_counter())))
        settled = server.rss()
        time.sleep(0.5)  # the last lines of output
        errors = {k: v - errors0[k] for k, v in server.log.snapshot().items()}
    finally:
        try:
            mon.stop()
        finally:
            if shared is None:
                server.stop()
    row = Row(name, out, before, (own, kids, total), after, settled, a.settle, errors, cpu, wall,
              str(server.log_path))
    row.checks = checks(row, a)
    print_details(row)
    return row


def checks(row: Row, a) -> list[tuple[str, bool | None, str]]:
    """(target, met, measured) for the row; met is None when the target does not apply as run."""
    o = row.outcome
    out: list[tuple[str, bool | None, str]] = []
    ready = o.all_ready_s if o.ok == o.sessions else None
    p95 = pct(o.steps_ms, 95)

    def add(target: str, value: float | None, limit: float, shown: str) -> None:
        out.append((target, None if value is None else value <= limit, shown))

    def ready_check(target: str, limit: float) -> None:
        if ready is None:  # a session never showed its readout (or failed later): missed
            out.append((target, False, f"{fmt(o.all_ready_s, 1)} s, {o.sessions - o.ok} failed"))
        else:
            add(target, ready, limit, f"{fmt(ready, 1)} s")

    if row.name == "browsers":
        ready_check("N=10 distinct: ready<=10s", 10.0)
        add("p95<=1s", p95, 1000.0, f"{fmt(p95)} ms")
    elif row.name == "light":
        ready_check("N=30 default URL: ready<=15s", 15.0)
        add("p95<=2s", p95, 2000.0, f"{fmt(p95)} ms")
    elif row.name == "gets":
        d = o.extra.get("delay_s")
        if d is None:
            out.append(("GETs delay readout<=1s", False, "a page showed no readout"))
        else:
            add("GETs delay readout<=1s", d, 1.0, f"{fmt(d, 2)} s")
    elif row.name == "long":
        g = o.extra.get("rss_growth_mb")
        if g is None:
            out.append((f"{a.long_steps} steps: RSS growth<=20MB", False, "the page failed"))
        else:
            add(f"{a.long_steps} steps: RSS growth<=20MB", g, 20.0, f"{fmt(g, 1)} MB")
    if o.ok < o.sessions:
        out.append(("all sessions ok", False, f"{o.sessions - o.ok} of {o.sessions} failed"))
    tb = row.errors["tracebacks"]
    out.append(("0 tracebacks", tb == 0, str(tb)))
    b, s = sum(row.rss_before), sum(row.rss_settled)
    rel = (s - b) / b if b else None
    out.append((f"RSS {row.settle_s:g}s after close within 10%", None if rel is None else abs(rel) <= 0.10,
                f"{fmt(None if rel is None else 100 * rel, 1)} %"))
    return out


def print_details(row: Row) -> None:
    o = row.outcome
    print(f"   sessions ok {o.ok}/{o.sessions}; ready p50 {fmt(pct(o.ready_s, 50), 2)} s, "
          f"all {fmt(o.all_ready_s, 2)} s; steps {len(o.steps_ms)}: p50 {fmt(pct(o.steps_ms, 50))} ms, "
          f"p95 {fmt(pct(o.steps_ms, 95))} ms, max {fmt(max(o.steps_ms) if o.steps_ms else None)} ms")
    for n in o.notes:
        print("   " + n)
    print(f"   server RSS MB before {row.rss_before[0]:.0f}, peak {row.rss_peak[0]:.0f}, after "
          f"{row.rss_after[0]:.0f}, {row.settle_s:g} s later {row.rss_settled[0]:.0f}; workers "
          f"{row.rss_before[1]:.0f}/{row.rss_peak[1]:.0f}/{row.rss_after[1]:.0f}/{row.rss_settled[1]:.0f}")
    if o.extra.get("rss_all_open_mb"):
        own, kids = o.extra["rss_all_open_mb"]
        print(f"   with all sessions open (done): server {own:.0f} MB, workers {kids:.0f} MB")
    print(f"   server CPU {row.server_cpu_s:.1f} s over {row.wall_s:.1f} s; server output: "
          + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in row.errors.items()))
    for f in o.failures[:10]:
        print("   FAILED " + f)
    if len(o.failures) > 10:
        print(f"   ... and {len(o.failures) - 10} more failures")


def summary(rows: list[Row]) -> str:
    headers = ["scenario", "sessions", "all-ready s", "step p50 ms", "step p95 ms",
               "server RSS MB before/peak/after/settled", "workers RSS MB", "errors tb/uf", "targets"]
    body = []
    for r in rows:
        o = r.outcome
        ready = fmt(o.all_ready_s, 2)
        if r.name == "gets":
            ready += f" (alone {fmt(o.extra.get('baseline_ready_s'), 2)})"
        body.append([
            r.name,
            f"{o.ok}/{o.sessions}",
            ready,
            fmt(pct(o.steps_ms, 50)),
            fmt(pct(o.steps_ms, 95)),
            "/".join(f"{v:.0f}" for v in (r.rss_before[0], r.rss_peak[0], r.rss_after[0], r.rss_settled[0])),
            "/".join(f"{v:.0f}" for v in (r.rss_before[1], r.rss_peak[1], r.rss_after[1], r.rss_settled[1])),
            f"{r.errors['tracebacks']}/{r.errors['update_failed']}",
            "; ".join(f"{t} {v} {'ok' if m else '-' if m is None else 'MISSED'}" for t, m, v in r.checks),
        ])
    return table(headers, body)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", action="append", choices=[*SCENARIOS, "all"],
                    help="repeatable; default all: " + ", ".join(SCENARIOS))
    ap.add_argument("--browsers", type=int, default=10, help="browser sessions (scenario browsers)")
    ap.add_argument("--light", type=int, default=30, help="light clients (scenarios light, light-distinct)")
    ap.add_argument("--gets", type=int, default=20, help="plain GETs (scenario gets)")
    ap.add_argument("--gets-mode", choices=["after", "overlap"], default="after",
                    help="open the real page after the GET responses (default) or while they are served")
    ap.add_argument("--gets-distinct", action="store_true", help="a different ?eta2= per GET")
    ap.add_argument("--steps", type=int, default=3, help="slider steps per session")
    ap.add_argument("--pause", type=float, default=1.0, help="s between a session's steps")
    ap.add_argument("--long-steps", type=int, default=200)
    ap.add_argument("--long-pause", type=float, default=0.2, help="s between the long session's steps")
    ap.add_argument("--long-pattern", choices=["alternate", "sweep"], default="alternate")
    ap.add_argument("--long-budget", type=float, default=900.0, help="s at most for the long steps")
    ap.add_argument("--timeout", type=float, default=120.0, help="s until a session must show its readout")
    ap.add_argument("--step-timeout", type=float, default=60.0, help="s until a step must show a new value")
    ap.add_argument("--settle", type=float, default=60.0, help="s after close for the settled RSS")
    ap.add_argument("--idle", type=float, default=3.0, help="s after server start before 'before'")
    ap.add_argument("--quiet", type=float, default=3.0, help="s to let a page's background work finish")
    ap.add_argument("--server-arg", action="append", default=[], metavar="FLAG",
                    help="extra flag for python -m app (repeatable; write --server-arg=--no-3d)")
    ap.add_argument("--reuse-server", action="store_true", help="one server for all scenarios")
    ap.add_argument("--trace", action="store_true", help="MICRODISK_TRACE=1 for the server (into its log)")
    ap.add_argument("--count", action="append", default=[], metavar="TEXT",
                    help="also count server output lines containing TEXT (repeatable; e.g. with --trace)")
    ap.add_argument("--log-dir", default=str(ROOT / "artifacts" / "bench_load"))
    ap.add_argument("--json", metavar="FILE", help="write the summary (and per-session data) as JSON")
    a = ap.parse_args()
    names = [s for s in SCENARIOS if not a.scenario or "all" in a.scenario or s in a.scenario]
    needs_browser = any(n in ("browsers", "gets", "long") for n in names)
    if needs_browser and not os.path.exists(CHROMIUM):
        sys.exit(f"{CHROMIUM} not found (Debian's chromium package)")
    Path(a.log_dir).mkdir(parents=True, exist_ok=True)
    print(f"scenarios: {', '.join(names)}; server: python -m app {' '.join(a.server_arg)} "
          f"({'one server' if a.reuse_server else 'a fresh server per scenario'}); "
          f"{psutil.cpu_count()} CPUs")
    shared = None
    if a.reuse_server:
        shared = Server(a.server_arg, Path(a.log_dir) / "server.log", a.trace, a.count)
    rows: list[Row] = []
    try:
        if shared is not None:
            time.sleep(a.idle)
        for name in names:
            rows.append(run_scenario(name, a, shared))
    except KeyboardInterrupt:
        print("interrupted: partial results", file=sys.stderr)
    finally:
        if shared is not None:
            shared.stop()
    print("\nsummary (ready: from the start until every session shows its readout; steps: gap slider step "
          "-> new readout; RSS in MB)")
    print(summary(rows))
    if a.json:
        doc = {
            "argv": sys.argv[1:],
            "cpus": psutil.cpu_count(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "scenarios": [r.to_dict() for r in rows],
        }
        Path(a.json).write_text(json.dumps(doc, indent=1, default=str))
        print(f"JSON: {a.json}")


if __name__ == "__main__":
    main()
