"""Fill the engine's cache for the default page at start-up (the whole class then shares it)."""

from __future__ import annotations

import asyncio
import logging

from solver.params import PRESETS

from .engine import BACKGROUND, Engine

log = logging.getLogger("app")


async def warm_cache(engine: Engine, ns: range = range(0, 11), count: int = 3) -> None:
    """The default page's spectrum (paper preset, both fluids, rigid vessel)."""
    try:
        await asyncio.gather(*(engine.modes(PRESETS["paper"], "both", "rigid", n, count, BACKGROUND)
                               for n in ns))
    except Exception as exc:  # noqa: BLE001 - a cold cache only costs time
        log.warning("warm-up failed: %s", exc)
