"""Browser latency of the explorer (Playwright, Debian headless Chromium).

    python benchmarks/bench_app.py [--repeat 5]

Starts ``python -m app`` on a free loopback port and reports, per slider step (gap slider moved by the
keyboard, i.e. one value change + release): slider change -> updated spectrum readout, and slider change
-> updated field view (its caption shows the new root).  Targets: 150 ms / 400 ms."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_app import CHROMIUM, free_port, start_server, stop_server  # noqa: E402

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    from playwright.sync_api import sync_playwright

    port = free_port()
    proc = start_server(port, "--no-3d")
    spectrum, field = [], []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": 1500, "height": 1100})
            page.goto(f"http://127.0.0.1:{port}/")
            page.locator(".md-readout .md-abs-nd").wait_for(timeout=60_000)
            page.wait_for_timeout(3000)
            handle = page.locator(".md-slider-gap_um .noUi-handle").first
            for _ in range(a.repeat):
                before = page.locator(".md-readout .md-abs-nd").inner_text()
                handle.focus()
                t0 = time.perf_counter()
                handle.press("ArrowRight")
                readout = page.locator(".md-readout .md-abs-nd")
                while readout.inner_text() == before and time.perf_counter() - t0 < 30:
                    pass
                spectrum.append(time.perf_counter() - t0)
                new = readout.inner_text()
                caption = page.locator(".md-field-caption div").first
                while f"= {new}." not in caption.inner_text() and time.perf_counter() - t0 < 30:
                    pass
                field.append(time.perf_counter() - t0)
                page.wait_for_timeout(500)
            browser.close()
    finally:
        stop_server(proc)
    for name, xs, target in (("slider -> spectrum", spectrum, 0.150), ("slider -> field", field, 0.400)):
        print(
            f"{name}: median {1e3 * statistics.median(xs):.0f} ms, max {1e3 * max(xs):.0f} ms "
            f"(target {1e3 * target:.0f} ms, n={len(xs)})"
        )


if __name__ == "__main__":
    main()
