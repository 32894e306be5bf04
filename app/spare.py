"""A spare page per server process: the default page, built while the process is idle and handed to
the next browser that opens a page.

A new session's page is built when its browser opens the websocket (Panel's ``reuse_sessions``
answers the GET from a cached page at once): ~0.3-0.5 s of the event loop while the browser, its
scripts loaded, waits with nothing to do.  Here each server process keeps one default page built
in advance (Bokeh's own steps of ``ApplicationContext.create_session_if_needed``, with a
placeholder session id).  A websocket that opens a new session takes it over: its session id,
request and token are set, and the session starts with its page already built.  A page is dormant
until a browser opens it (``Explorer.attached``: nothing computed or drawn), so a URL with query
arguments is applied to the spare first (``Explorer.adopt``: the state, and every widget and view
with it, as a page built for that URL), unless it asks for what is chosen when a page is built (a
layout, a theme, a stack of layers).  A reconnection, such a URL, or no spare ready: Bokeh's own
path.  Either way, the page is opened (``Explorer.attached``) before the browser pulls its
document.

A spare is built once the process has been idle for :data:`SPARE_IDLE_S` (no new session, no
input, no page waiting to be completed), so that a classroom's burst of arrivals and its students'
inputs never wait behind it.  It is not counted among the live sessions (``/health``) until it is
handed over.
"""

from __future__ import annotations

import logging
import os
import time
import traceback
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
    """The new sessions of one application context (one server process's ``/``): each opened as
    its websocket opens, and the spare default page (unless ``spares`` is False)."""

    def __init__(self, context: Any, io_loop: Any, spares: bool = True) -> None:
        self.context = context
        self.io_loop = io_loop
        self.spares = spares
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
        found = _page_payload(request, token) if new and self.spare is not None else None
        if found is not None and self._adopted(found[1]):
            session = self._hand_over(session_id, request, token, found[0])
        else:
            session = await self._original(session_id, request, token)
        if _websocket(request):
            _open(session)
        if new:
            self.schedule()
        return session

    def _adopted(self, args: dict[str, str]) -> bool:
        """The spare page has taken the URL's values ``args`` (none: the default page)."""
        if not args:
            return True
        from bokeh.core.property.validation import validate
        from panel.io.state import set_curdoc

        doc, _, explorer = self.spare
        if explorer is None:
            return False
        try:
            with set_curdoc(doc), validate(False):   # as when a page is built (app.__main__.create_app)
                return explorer.adopt(args)
        except Exception:  # noqa: BLE001 - a page half changed is no spare: Bokeh's path builds one
            log.warning("spare page could not take %s", args, exc_info=True)
            self.io_loop.add_callback(self._discard, self.spare)
            self.spare = None
            return False

    async def _discard(self, spare: tuple[Any, Any, Any]) -> None:
        """A spare page that will never be a session: its session hooks run (Panel forgets its
        views, the explorer its jobs) and its document is destroyed, as Bokeh discards a session."""
        from bokeh.server.session import ServerSession

        doc, session_context, _ = spare
        try:
            ServerSession(_PLACEHOLDER, doc, io_loop=self.io_loop).destroy()
            await self.context._application.on_session_destroyed(session_context)
        except Exception:  # noqa: BLE001 - best effort: the page is already out of use
            log.warning("spare page not discarded cleanly", exc_info=True)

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
        if self.spares and self.spare is None and not self._scheduled:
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
        if not self.spares or self.spare is not None or self._building:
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
        explorer = _explorer_of(doc)
        if explorer is not None:
            LIVE.discard(explorer)   # not a session until a browser takes it
        self.spare = doc, session_context, explorer
        self.built += 1
        trace(f"spare page built (pid {os.getpid()}): {1e3 * (time.perf_counter() - t0):.0f} ms")


def _websocket(request: Any) -> bool:
    """``request`` is a websocket's (Bokeh's ``/ws``), not a page's GET."""
    return request is not None and str(getattr(request, "path", "")).endswith("/ws")


def _explorer_of(doc: Any):
    """The explorer (``app.session.Explorer``) whose page is ``doc``, or None."""
    return next((e for e in list(LIVE) if e.jobs.doc is doc), None)


def _open(session: Any) -> None:
    """A browser has opened ``session``'s websocket: its page is opened (``Explorer.attached``)
    before the browser pulls the document."""
    import panel as pn
    from panel.io.state import set_curdoc

    doc = session.document
    explorer = _explorer_of(doc)
    if explorer is None:
        return
    try:
        with set_curdoc(doc), pn.io.hold(doc):
            explorer.attached()
    except Exception:  # noqa: BLE001 - the page is served all the same; the status says what failed
        log.warning("page not opened: %s", traceback.format_exc(limit=3))


def _page_payload(request: Any, token: str | None) -> tuple[dict, dict[str, str]] | None:
    """A websocket's token payload and its URL's query values, else None.  The query values are its
    page's (carried in the token), or a Bokeh client's own, read where the token has none, as Bokeh
    does."""
    from bokeh.server.contexts import _RequestProxy
    from bokeh.util.token import get_token_payload

    from .state import query_values

    if not _websocket(request) or not token:
        return None
    try:
        payload = get_token_payload(token)
    except Exception:  # noqa: BLE001 - a token Bokeh will refuse itself
        return None
    own = _RequestProxy(request, arguments=payload.get("arguments"), cookies={}, headers={}).arguments
    return payload, query_values(own)


def install(server: Any, path: str = "/", spares: bool = True) -> SparePage | None:
    """Open the new sessions of ``path`` in this process's server (a Bokeh ``Server``) as their
    websockets open, and keep a spare page of it unless ``spares`` is False."""
    context = server._tornado._applications.get(path)
    if context is None:
        return None
    return SparePage(context, server.io_loop, spares)
