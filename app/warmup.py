"""Fill the engine's cache for the default page at start-up (the whole class then shares it)."""

from __future__ import annotations

import asyncio
import logging

from solver.params import PRESETS

from .engine import BACKGROUND, Engine
from .state import ExplorerState

log = logging.getLogger("app")


async def warm_cache(engine: Engine) -> None:
    """The spectrum of the page a new session opens with (:class:`ExplorerState`'s defaults)."""
    st = ExplorerState()
    try:
        await asyncio.gather(*(engine.modes(PRESETS[st.preset], st.case, st.vessel, n, st.count, BACKGROUND)
                               for n in st.ns()))
    except Exception as exc:  # noqa: BLE001 - a cold cache only costs time
        log.warning("warm-up failed: %s", exc)
