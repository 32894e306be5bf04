"""Browser latency of the explorer (Playwright, Debian headless Chromium).

    python benchmarks/bench_app.py [--repeat 6] [--trace FILE]

Starts ``python -m app`` on a free loopback port and moves the gap slider by the keyboard (one value
change + release per step).  The times are taken in the page (``performance.now()``, a
requestAnimationFrame watcher started just before the key press; the benchmark awaits the watcher's
promise in one call, so no polling over the DevTools protocol competes with the page for its main
thread), from the key press to:

- *readout*: the selected mode's |ω| in ``md-readout`` shows the new root;
- *spectrum*: the spectrum's lowest-root source (Bokeh model ``md-lowest``) holds the new values and
  a frame has been drawn since;
- *field*: the field view's caption names the new root (its data arrive in the same message);
- *streamlines*: the field's streamlines (Bokeh model ``md-streamlines``, their own task after the
  field) have been redrawn.

Each is printed from the watcher's start (as in every session before eighteen) and from the key
event's own time stamp (``KeyboardEvent.timeStamp``: when the browser received the key); the
difference is the test driver's dispatch of the key press (a DevTools round trip, 10-30 ms), which no
user's key press goes through.

Then *drag*: the gap slider's handle is dragged 240 px in 2 s (24 pointer moves, 83 ms apart, as a
slow hand; dispatched by a timer in the page, so that no round trip of the test driver spaces them
out), and the page logs every time the spectrum changes; printed: the updates shown during the
drag, the longest wait between two (target: an update at least every 150 ms), the longest interval
between two moves (the page's timers run late when the machine is busy: the hand's position itself
came late) and the longest wait from a move to the next update.

Then *fresh page*: a new browser context opens the page and the time from ``goto`` until the readout
shows a root is taken, three times with the default URL (its roots are in the server's cache, as
for every student after the first) and three times with a ``?eta2=`` of its own (computed).  The
readout's arrival is taken in the page, as the others: a requestAnimationFrame watcher (installed
before the page's own scripts) notes the first frame in which the readout's |ω| is laid out,
visible and not empty, on the page's clock (``performance.timeOrigin``), against the wall-clock
time of ``goto``; the benchmark awaits the watcher's promise in one call (Playwright's own wait for
the element, as before session nineteen, polled the page as it loaded and returned 0.5-1.2 s late).
The fresh pages are opened 3.5 s apart, as students arriving one by one: each server process then
has its spare default page ready (``app/spare.py``; a burst of arrivals takes the spares first and
then has its pages built as they connect, as ``benchmarks/bench_load.py`` measures).

Targets (issue 9): slider -> spectrum p95 <= 100 ms, slider -> field p95 <= 250 ms, fresh page
<= 2 s.  First and last, a yardstick of the machine's phase (bench_solver's mpmath determinant:
pure Python, the same code in every session), so that runs of different phases can be told apart.
``--trace FILE``: the server's per-job timings (``MICRODISK_TRACE``) with the
benchmark's own events on the same clock (CLOCK_MONOTONIC)."""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from conftest import CHROMIUM_ARGS as ARGS  # noqa: E402
from test_app import CHROMIUM, free_port, start_server, stop_server  # noqa: E402

# Installs window.__md: records when readout / spectrum / field first show a new root.
# The first element matching a CSS selector, depth-first through nested shadow roots (Bokeh's views).
FIND_JS = """
  const find = (root, sel) => {
    const hit = root.querySelector(sel);
    if (hit) return hit;
    for (const el of root.querySelectorAll('*')) {
      if (el.shadowRoot) { const h = find(el.shadowRoot, sel); if (h) return h; }
    }
    return null;
  };
"""

WATCH_JS = """
() => {
""" + FIND_JS + """
  const hosts = {};
  const text = (cls, inner) => {
    const h = hosts[cls] || (hosts[cls] = find(document, '.' + cls)); if (!h) return '';
    const root = h.shadowRoot || h;
    const el = inner ? root.querySelector(inner) : root;
    return el ? el.textContent : '';
  };
  const lowest = () => {
    for (const doc of Bokeh.documents) {
      const src = doc.get_model_by_name('md-lowest');
      if (src) { const d = src.data; return JSON.stringify(Array.from(d instanceof Map ? d.get('y') : d.y)); }
    }
    return '';
  };
  if (!WebSocket.prototype.__md) {       // when the first message after the key press leaves
    const send = WebSocket.prototype.send;
    WebSocket.prototype.send = function (...args) {
      const w = window.__md;
      if (w && w.sent === null) w.sent = performance.now() - w.t0;
      return send.apply(this, args);
    };
    WebSocket.prototype.__md = true;
  }
  const streams = () => {                 // the field's streamlines: their data object, its length
    for (const doc of Bokeh.documents) {
      const src = doc.get_model_by_name('md-streamlines');
      if (src) { const d = src.data; return [d, (d instanceof Map ? d.get('x') : d.x).length]; }
    }
    return [null, 0];
  };
  const w = {t0: performance.now(), key: null, sent: null, readout0: text('md-readout', '.md-abs-nd'),
             spectrum0: lowest(), streams0: streams()[0], readout: null, spectrum: null, field: null,
             streamlines: null, done: false, value: null};
  // resolved when all four are shown (or after 30 s): the benchmark awaits it in one call, so that
  // no DevTools round trip polls the page's main thread meanwhile (a poll every 100 ms took
  // 4-19 ms of it, in a devtools timeline, beside the page's own work)
  w.finished = new Promise((resolve) => { w.resolve = resolve; });
  window.__md = w;
  // when the key press reached the page (its event's time stamp, on the performance.now() clock)
  document.addEventListener('keydown', (e) => { if (w.key === null) w.key = e.timeStamp - w.t0; },
                            {capture: true, once: true});
  const tick = () => {
    const now = performance.now();
    if (w.readout === null) {
      const v = text('md-readout', '.md-abs-nd');
      if (v && v !== w.readout0) { w.readout = now - w.t0; w.value = v; }
    }
    if (w.spectrum === null && lowest() !== w.spectrum0) w.spectrum = now - w.t0;
    if (w.field === null && w.value && text('md-field-caption').includes('= ' + w.value + '.'))
      w.field = now - w.t0;
    if (w.streamlines === null && w.field !== null) {
      const [d, length] = streams();
      if (d !== w.streams0 && length > 0) w.streamlines = now - w.t0;
    }
    w.done = w.readout !== null && w.spectrum !== null && w.field !== null && w.streamlines !== null;
    if (!w.done && now - w.t0 < 30000) requestAnimationFrame(tick); else w.resolve(w.done);
  };
  requestAnimationFrame(tick);
}
"""


# Installs window.__drag and drags the gap slider's handle from inside the page: mouse events on a
# timer (a round trip of Playwright's mouse per move took 70-300 ms on the loaded machine, so the
# moves themselves came 120-330 ms apart); records the times (ms) of the moves and of every change
# of the spectrum's lowest-root source.
DRAG_JS = """
([moves, step, interval]) => {
""" + FIND_JS + """
  const lowest = () => {
    for (const doc of Bokeh.documents) {
      const src = doc.get_model_by_name('md-lowest');
      if (src) { const d = src.data; return JSON.stringify(Array.from(d instanceof Map ? d.get('y') : d.y)); }
    }
    return '';
  };
  const host = find(document, '.md-slider-gap_um');
  const handle = find(host.shadowRoot || host, '.noUi-handle');
  const box = handle.getBoundingClientRect();
  const x0 = box.left + box.width / 2, y0 = box.top + box.height / 2;
  const w = {t0: performance.now(), times: [], moves: [], last: lowest(), stop: false, done: false};
  w.finished = new Promise((resolve) => { w.resolve = resolve; });   // awaited, never polled
  window.__drag = w;
  const tick = () => {
    const v = lowest();
    if (v !== w.last) { w.last = v; w.times.push(performance.now() - w.t0); }
    if (!w.stop) requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
  // noUiSlider listens to mouse events in Chromium (navigator.pointerEnabled is undefined)
  const opts = (x, buttons) => ({bubbles: true, composed: true, cancelable: true, clientX: x, clientY: y0,
                                 buttons, button: 0, view: window});
  handle.dispatchEvent(new MouseEvent('mousedown', opts(x0, 1)));
  let i = 0;
  const move = () => {
    i += 1;
    w.moves.push(performance.now() - w.t0);
    handle.dispatchEvent(new MouseEvent('mousemove', opts(x0 + step * i, 1)));
    if (i < moves) { setTimeout(move, interval); return; }
    setTimeout(() => {
      w.duration = performance.now() - w.t0;
      handle.dispatchEvent(new MouseEvent('mouseup', opts(x0 + step * i, 0)));
      w.done = true;
      w.resolve(true);
    }, interval);
  };
  setTimeout(move, 0);
}
"""


def drag(page, moves: int = 24, step_px: float = 10.0,
         interval_ms: float = 83.0) -> tuple[int, float, float, float, float]:
    """Drag the gap slider's handle slowly (from inside the page, :data:`DRAG_JS`); (spectra shown
    during the drag, longest wait between two updates (ms, from the first move to the last move plus
    one interval), drag duration (ms), longest interval between two moves (ms), longest wait from a
    move to the next update (ms))."""
    page.evaluate(DRAG_JS, [moves, step_px, interval_ms])
    page.evaluate("() => window.__drag.finished")
    w = page.evaluate(
        "() => { window.__drag.stop = true; const {finished, resolve, ...w} = window.__drag; return w; }")
    start, duration = w["moves"][0], w["duration"]
    times = [t for t in w["times"] if start <= t <= duration]
    gaps = [b - a for a, b in zip([start, *times], [*times, duration])]
    move_gaps = [b - a for a, b in zip(w["moves"], w["moves"][1:])]
    # from each update (or the start), the first move after it, to the next update: how long a
    # position the hand has reached waits to be shown
    lags = []
    for a, b in zip([start - 1e-9, *times], [*times, duration]):
        moved = [m for m in w["moves"] if a < m < b]
        if moved:
            lags.append(b - moved[0])
    return len(times), max(gaps), duration - start, max(move_gaps), max(lags)


# Installed before the page's scripts: window.__md_readout = the page time (ms) of the first frame
# in which the readout's |ω| is laid out, visible and not empty.
FRESH_JS = """
(() => {
""" + FIND_JS + """
  const tick = () => {
    const el = document.body ? find(document, '.md-abs-nd') : null;
    if (el && el.getBoundingClientRect().width > 0 && el.checkVisibility() && el.textContent.trim()) {
      window.__md_readout = performance.now();
      shown(window.__md_readout);
    } else if (performance.now() < 60000) {
      requestAnimationFrame(tick);
    } else {
      shown(null);
    }
  };
  let shown = null;
  window.__md_shown = new Promise((resolve) => { shown = resolve; });   // awaited, never polled
  requestAnimationFrame(tick);
})();
"""


def yardstick() -> float:
    """The machine's phase (s): bench_solver's mpmath determinant (30 digits, one frequency, pure
    Python), best of 3; the shared VM's speed varies by up to 1.5x between phases."""
    from solver import system
    from solver.mp import det_mp
    from solver.params import PAPER

    stack = system.build_stack(PAPER, "both", "elastic")
    times = []
    for _ in range(3):
        t = time.perf_counter()
        det_mp(stack, 2, 0.03j, 30)
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=6)
    ap.add_argument("--trace", metavar="FILE", help="write the server's per-job timings to FILE")
    ap.add_argument("--fresh", type=int, default=3, help="fresh pages of each kind")
    ap.add_argument("--fresh-only", action="store_true", help="only the fresh pages")
    a = ap.parse_args()
    if a.trace:
        Path(a.trace).write_text("")
        os.environ["MICRODISK_TRACE"] = str(Path(a.trace).resolve())
    from playwright.sync_api import sync_playwright

    before = yardstick()
    port = free_port()
    proc = start_server(port, "--no-3d")
    times: dict[str, list[float]] = {"readout": [], "spectrum": [], "field": [], "streamlines": []}
    keys: list[float] = []   # when the key event reached the page (s after the watcher started)
    pages: dict[str, list[float]] = {"default URL": [], "own ?eta2=": []}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": 1500, "height": 1100})
            page.goto(f"http://127.0.0.1:{port}/")
            page.locator(".md-readout .md-abs-nd").wait_for(timeout=60_000)
            page.locator(".md-field-caption div", has_text="|ω| a1²/ν").wait_for(timeout=60_000)
            page.wait_for_timeout(3000)
            handle = page.locator(".md-slider-gap_um .noUi-handle").first
            for _ in range(0 if a.fresh_only else a.repeat):
                handle.focus()
                page.evaluate(WATCH_JS)
                t0 = time.perf_counter()
                handle.press("ArrowRight")
                if not page.evaluate("() => window.__md.finished"):
                    print("watcher:", page.evaluate("() => window.__md"), file=sys.stderr)
                    raise TimeoutError("the key press was not shown within 30 s")
                w = page.evaluate("() => { const {finished, resolve, ...w} = window.__md; return w; }")
                for k in times:
                    times[k].append(w[k] / 1e3)
                keys.append(w["key"] / 1e3)
                if a.trace:  # perf_counter is CLOCK_MONOTONIC: comparable with the server's trace
                    with open(a.trace, "a") as f:
                        f.write(f"[trace {t0:.3f}] BENCH key press (message sent after {w['sent']:.0f} ms)\n")
                        for k in times:
                            f.write(f"[trace {t0 + w[k] / 1e3:.3f}] BENCH {k} shown\n")
                page.wait_for_timeout(1500)  # let the higher roots finish (not measured)
            drags = []
            for _ in range(0 if a.fresh_only else 3):  # each from the default page
                page.goto(f"http://127.0.0.1:{port}/")
                page.locator(".md-field-caption div", has_text="|ω| a1²/ν").wait_for(timeout=60_000)
                page.wait_for_timeout(3000)
                drags.append(drag(page))
                page.wait_for_timeout(2000)
            for i in range(2 * a.fresh):
                context = browser.new_context(viewport={"width": 1500, "height": 1100})
                context.add_init_script(FRESH_JS)
                fresh = context.new_page()
                query = "" if i < a.fresh else f"?eta2={0.00700 + 1e-5 * i:.5f}"
                time.sleep(3.5)   # students one by one (the spare pages are ready again)
                wall = time.time()
                fresh.goto(f"http://127.0.0.1:{port}/{query}")
                if fresh.evaluate("() => window.__md_shown") is None:
                    raise TimeoutError("the fresh page showed no readout within 60 s")
                shown = fresh.evaluate("performance.timeOrigin + window.__md_readout") / 1e3 - wall
                pages["default URL" if i < a.fresh else "own ?eta2="].append(shown)
                context.close()
            browser.close()
    finally:
        stop_server(proc)
    print(f"machine yardstick (bench_solver's mpmath determinant, best of 3): {1e3 * before:.1f} ms before, "
          f"{1e3 * yardstick():.1f} ms after (session eleven: 25-27 ms)")
    for name, target in (("readout", 0.100), ("spectrum", 0.100), ("field", 0.250), ("streamlines", None)):
        xs = times[name]
        if not xs:
            continue
        p95 = statistics.quantiles(xs, n=20, method="inclusive")[-1] if len(xs) > 1 else xs[0]
        from_key = [x - k for x, k in zip(xs, keys)]
        p95_key = statistics.quantiles(from_key, n=20, method="inclusive")[-1] if len(xs) > 1 else from_key[0]
        print(
            f"slider -> {name}: median {1e3 * statistics.median(xs):.0f} ms, p95 {1e3 * p95:.0f} ms, "
            f"max {1e3 * max(xs):.0f} ms ("
            + (f"target p95 {1e3 * target:.0f} ms, " if target else "no target, ") + f"n={len(xs)}); "
            f"from the key event: median {1e3 * statistics.median(from_key):.0f} ms, "
            f"p95 {1e3 * p95_key:.0f} ms"
        )
    if keys:
        print(f"the key event reached the page {1e3 * statistics.median(keys):.0f} ms (median; max "
              f"{1e3 * max(keys):.0f} ms) after the watcher started: the test driver's dispatch")
    for shown, gap, duration, move_gap, lag in drags:
        print(f"drag of the gap slider for {duration / 1e3:.1f} s: {shown} spectra shown, longest wait "
              f"{gap:.0f} ms (target: an update at least every 150 ms); longest interval between two "
              f"moves {move_gap:.0f} ms, longest wait from a move to the next update {lag:.0f} ms")
    for name, shown in pages.items():
        print(f"fresh page ({name}) -> readout shown: {', '.join(f'{x:.2f}' for x in shown)} s, median "
              f"{statistics.median(shown):.2f} s (target 2 s)")


if __name__ == "__main__":
    main()
