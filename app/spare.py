"""A spare page per server process: the default page, built while the process is idle and handed to
the next browser that opens it.

A new session's page is built when its browser opens the websocket (Panel's ``reuse_sessions``
answers the GET from a cached page at once): ~0.3 s of the event loop while the browser, its
scripts loaded, waits with nothing to do.  Here each server process keeps one default page built
in advance (Bokeh's own steps of ``ApplicationContext.create_session_if_needed``, with a
placeholder session id); a websocket that opens a new session of the default URL (no query
arguments) takes it over: its session id, request and token are set, and the session starts with
its page already built.  Any other URL, a reconnection, or no spare ready: Bokeh's own path.

A spare is built once the process has been idle for :data:`SPARE_IDLE_S` (no new session, no
input, no page waiting to be completed), so that a classroom's burst of arrivals and its students'
inputs never wait behind it.  It is not counted among the live sessions (``/health``) until it is
handed over.
"""

from __future__ import annotations

import logging
import os
import time
import weakref
from typing import Any

from .jobs import idle
from .session import LIVE
from .trace import trace

log = logging.getLogger("app")

#: a spare is built once no session has been created, and no session has had an input, for this
#: long (s); checked every SPARE_CHECK_S (s)
SPARE_IDLE_S = 2.0
SPARE_CHECK_S = 0.5
_PLACEHOLDER = "microdisk-spare-page"


class SparePage:
    """The spare default page of one application context (one server process's ``/``)."""

    def __init__(self, context: Any, io_loop: Any) -> None:
        self.context = context
        self.io_loop = io_loop
        self.spare: tuple[Any, Any, Any] | None = None   # (document, session context, its Explorer)
        self.built = 0
        self._last_session = time.monotonic()
        self._original = context.create_session_if_needed
        context.create_session_if_needed = self.create_session_if_needed
        self._scheduled = False
        self._building = False   # a build awaits Panel's session hooks: no second one meanwhile

    # ---- Bokeh's hook ------------------------------------------------------------------------
    async def create_session_if_needed(self, session_id: str, request: Any = None, token: str | None = None):
        """Bokeh's ``ApplicationContext.create_session_if_needed``, the spare taken over where it fits."""
        ctx = self.context
        new = session_id not in ctx._sessions and session_id not in ctx._pending_sessions
        if new:
            self._last_session = time.monotonic()
        payload = _default_payload(request, token) if new and self.spare is not None else None
        if payload is not None:
            session = self._hand_over(session_id, request, token, payload)
        else:
            session = await self._original(session_id, request, token)
        if new:
            self.schedule()
        return session

    def _hand_over(self, session_id: str, request: Any, token: str | None, payload: dict):
        from bokeh.server.contexts import _RequestProxy
        from bokeh.server.session import ServerSession

        doc, session_context, explorer = self.spare
        self.spare = None
        if "cookies" in payload and "headers" in payload and "Cookie" not in payload["headers"]:
            payload["headers"]["Cookie"] = "; ".join(f"{k}={v}" for k, v in payload["cookies"].items())
        session_context._id = session_id
        session_context._request = _RequestProxy(request, arguments=payload.get("arguments"),
                                                 cookies=payload.get("cookies"),
                                                 headers=payload.get("headers"))
        session_context._token = token
        ctx = self.context
        session = ServerSession(session_id, doc, io_loop=ctx._loop, token=token)
        ctx._sessions[session_id] = session
        session_context._set_session(session)
        ctx._session_contexts[session_id] = session_context
        if explorer is not None:
            LIVE.add(explorer)
        trace(f"spare page handed over (pid {os.getpid()})")
        return session

    # ---- building ----------------------------------------------------------------------------
    def schedule(self) -> None:
        """Build a spare once the process is idle (:data:`SPARE_IDLE_S`), unless one is ready."""
        if self.spare is None and not self._scheduled:
            self._scheduled = True
            self.io_loop.call_later(SPARE_CHECK_S, self._maybe_build)

    async def _maybe_build(self) -> None:
        self._scheduled = False
        if self.spare is not None or self._building:
            return
        if time.monotonic() - self._last_session < SPARE_IDLE_S or not idle(SPARE_IDLE_S):
            self.schedule()
            return
        await self.try_build()

    async def try_build(self) -> bool:
        """:meth:`build`; False (logged) where it failed: pages are then built as Bokeh does."""
        try:
            await self.build()
        except Exception:  # noqa: BLE001 - without a spare, pages are built as Bokeh does
            log.warning("spare page not built", exc_info=True)
            return False
        return True

    async def build(self) -> None:
        """Bokeh's steps of creating a session's document, under a placeholder session id and
        with no request (the page of the default URL); nothing while one is ready or being built."""
        if self.spare is not None or self._building:
            return
        self._building = True
        try:
            await self._build()
        finally:
            self._building = False

    async def _build(self) -> None:
        from bokeh.document import Document
        from bokeh.server.contexts import BokehSessionContext, _RequestProxy

        ctx = self.context
        doc = Document()
        session_context = BokehSessionContext(_PLACEHOLDER, ctx.server_context, doc,
                                              logout_url=ctx._logout_url)
        session_context._request = _RequestProxy(None, arguments={}, cookies={}, headers={})
        session_context._token = None
        doc._session_context = weakref.ref(session_context)
        t0 = time.perf_counter()
        await ctx._application.on_session_created(session_context)
        ctx._application.initialize_document(doc)
        explorer = next((e for e in LIVE if e.jobs.doc is doc), None)
        if explorer is not None:
            LIVE.discard(explorer)   # not a session until a browser takes it
        self.spare = doc, session_context, explorer
        self.built += 1
        trace(f"spare page built (pid {os.getpid()}): {1e3 * (time.perf_counter() - t0):.0f} ms")


def _default_payload(request: Any, token: str | None) -> dict | None:
    """The token's payload of a websocket opening the default URL, else None.  Default: no query
    arguments, neither its page's (carried in the token) nor its own (a Bokeh client's, read where
    the token has none, as Bokeh does)."""
    from bokeh.server.contexts import _RequestProxy
    from bokeh.util.token import get_token_payload

    if request is None or not str(getattr(request, "path", "")).endswith("/ws") or not token:
        return None
    try:
        payload = get_token_payload(token)
    except Exception:  # noqa: BLE001 - a token Bokeh will refuse itself
        return None
    own = _RequestProxy(request, arguments=payload.get("arguments"), cookies={}, headers={}).arguments
    return None if own else payload


def install(server: Any, path: str = "/") -> SparePage | None:
    """Keep a spare page of ``path`` in this process's server (a Bokeh ``Server``)."""
    context = server._tornado._applications.get(path)
    if context is None:
        return None
    return SparePage(context, server.io_loop)
