"""Fill the root cache for the default page in the background at start-up."""

from __future__ import annotations

import threading

from solver.params import PRESETS

from . import compute


def warm_cache() -> threading.Thread:
    def run() -> None:
        try:
            compute.spectrum(PRESETS["paper"], "both", "rigid", range(0, 11), 3)
        except Exception:  # noqa: BLE001 - a cold cache only costs time
            pass

    t = threading.Thread(target=run, name="md-warmup", daemon=True)
    t.start()
    return t
