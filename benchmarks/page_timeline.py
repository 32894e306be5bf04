"""Where a fresh page's time goes (Playwright, Debian headless Chromium).

    python benchmarks/page_timeline.py [--pages 4] [--own] [--url URL]

Opens the explorer in new browser contexts, 3.5 s apart (as students one by one), and prints per page,
on the page's clock (ms from the navigation's start): the HTML's first byte and its end, the end of
DOMContentLoaded (the scripts have run), the websocket's creation, open and first message (between
the open and the first message the server builds the session's page, unless a spare page is ready:
``app/spare.py``), the first large message (the document), the first frame with the readout shown
(``bench_app``'s watcher), and the main thread's long tasks (PerformanceObserver 'longtask': their
count and sum).  ``--own``: each page with a ``?eta2=`` of its own (a spare page takes its values; its
roots are computed).  Without ``--url`` it starts ``python -m app --no-3d`` on a free port."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from bench_app import FRESH_JS  # noqa: E402
from conftest import CHROMIUM_ARGS as ARGS  # noqa: E402
from test_app import CHROMIUM, free_port, start_server, stop_server  # noqa: E402

#: installed before the page's scripts: the websocket's times and message sizes, the long tasks
TIMELINE_JS = """
(() => {
  const tl = window.__tl = {ws: null, open: null, messages: [], longtasks: []};
  new PerformanceObserver((list) => {
    for (const e of list.getEntries()) tl.longtasks.push(e.duration);
  }).observe({type: 'longtask', buffered: true});
  const Native = window.WebSocket;
  window.WebSocket = function (...args) {
    const socket = new Native(...args);
    tl.ws = performance.now();
    socket.addEventListener('open', () => { tl.open = performance.now(); });
    socket.addEventListener('message', (e) => {
      const size = e.data.length || e.data.byteLength || e.data.size || 0;
      tl.messages.push([performance.now(), size]);
    });
    return socket;
  };
  window.WebSocket.prototype = Native.prototype;
  Object.assign(window.WebSocket, Native);
})();
"""

READ_JS = """() => {
  const n = performance.getEntriesByType('navigation')[0], tl = window.__tl;
  const doc = tl.messages.find(([, size]) => size > 20000);
  return {first_byte: n.responseStart, html: n.responseEnd, scripts: n.domContentLoadedEventEnd,
          ws: tl.ws, open: tl.open, first_message: tl.messages.length ? tl.messages[0][0] : null,
          document: doc ? doc[0] : null, readout: window.__md_readout,
          long_tasks: tl.longtasks.length, long_ms: tl.longtasks.reduce((a, b) => a + b, 0)};
}"""

COLUMNS = ("first_byte", "html", "scripts", "ws", "open", "first_message", "document", "readout",
           "long_tasks", "long_ms")


def main() -> None:
    from playwright.sync_api import sync_playwright

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pages", type=int, default=4)
    ap.add_argument("--own", action="store_true", help="a ?eta2= of its own per page")
    ap.add_argument("--url", help="an explorer already running (default: start one)")
    a = ap.parse_args()
    proc = None
    url = a.url
    if url is None:
        port = free_port()
        proc = start_server(port, "--no-3d")
        url = f"http://127.0.0.1:{port}/"
    rows = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            for i in range(a.pages):
                time.sleep(3.5)
                context = browser.new_context(viewport={"width": 1500, "height": 1100})
                context.add_init_script(TIMELINE_JS + FRESH_JS)
                page = context.new_page()
                page.goto(url + (f"?eta2={0.00700 + 1e-5 * (i + 1):.5f}" if a.own else ""))
                if page.evaluate("() => window.__md_shown") is None:
                    raise TimeoutError("the page showed no readout within 60 s")
                rows.append(page.evaluate(READ_JS))
                context.close()
            browser.close()
    finally:
        if proc is not None:
            stop_server(proc)
    print(f"{'page':>5s} " + " ".join(f"{c:>13s}" for c in COLUMNS) + "   (ms from the navigation's start)")
    for i, row in enumerate(rows):
        cells = (f"{row[c]:13.0f}" if row[c] is not None else f"{'-':>13s}" for c in COLUMNS)
        print(f"{i:5d} " + " ".join(cells))
    med = {c: statistics.median(r[c] for r in rows if r[c] is not None) for c in COLUMNS
           if any(r[c] is not None for r in rows)}
    print("median " + " ".join(f"{med[c]:12.0f}" if c in med else f"{'-':>12s}" for c in COLUMNS))
    wait = [r["first_message"] - r["open"] for r in rows if r["open"] is not None and r["first_message"]]
    if wait:
        print(f"websocket open -> first message (the session's page built, unless a spare was ready): "
              f"median {statistics.median(wait):.0f} ms, max {max(wait):.0f} ms")


if __name__ == "__main__":
    main()
