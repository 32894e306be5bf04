"""Opt-in timing trace (no Panel here): MICRODISK_TRACE=1 writes to stderr, =path appends to that file.

Timestamps are ``time.perf_counter()`` (CLOCK_MONOTONIC on Linux), so ``benchmarks/bench_app.py
--trace FILE`` can put the browser's events on the same clock."""

from __future__ import annotations

import os
import sys
import time

TRACE = os.environ.get("MICRODISK_TRACE", "")


def trace(message: str) -> None:
    if not TRACE:
        return
    line = f"[trace {time.perf_counter():.3f}] {message}\n"
    if TRACE == "1":
        sys.stderr.write(line)
    else:
        with open(TRACE, "a") as f:
            f.write(line)
