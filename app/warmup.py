"""Start-up: fill the engine's cache for the default page (the whole class then shares it) and
build the page once."""

from __future__ import annotations

import asyncio
import logging

from solver.params import PRESETS

from .engine import BACKGROUND, Engine
from .state import ExplorerState

log = logging.getLogger("app")


async def warm_cache(engine: Engine) -> None:
    """The spectrum of the page a new session opens with (:class:`ExplorerState`'s defaults), then
    one root with the other vessel: an elastic vessel's transfer basis has numba kernels of its
    own, compiled on first use (8 s measured in a fresh install, beside a CI run; later processes
    load them from the disk cache in ~0.1 s), which would otherwise fall on the first student to
    choose it."""
    st = ExplorerState()
    other = "elastic" if st.vessel == "rigid" else "rigid"
    try:
        await asyncio.gather(*(engine.modes(PRESETS[st.preset], st.case, st.vessel, n, st.count, BACKGROUND)
                               for n in st.ns()))
        await engine.modes(PRESETS[st.preset], st.case, other, 2, 1, BACKGROUND)
    except Exception as exc:  # noqa: BLE001 - a cold cache only costs time
        log.warning("warm-up failed: %s", exc)


async def warm_page(url: str, built=None, tries: int = 8) -> None:
    """GET the page: Panel builds its cached page for plain GETs, and every module a session
    needs is imported now, not in the first student's session (and the server's memory at rest
    already includes them).  With several server processes a GET lands on any of them: ``built()``
    says whether this process has built a page, and the GET is repeated until it has."""
    from tornado.httpclient import AsyncHTTPClient

    for _ in range(tries):
        try:
            await AsyncHTTPClient().fetch(url, request_timeout=60)
        except Exception as exc:  # noqa: BLE001 - a cold page only costs time
            log.warning("page warm-up failed: %s", exc)
            return
        if built is None or built():
            return
