"""The jobs of one browser session: asyncio tasks on the server's event loop that await the engine.

A job is a coroutine started by :meth:`SessionJobs.run` under a name ('spectrum', 'field', ...): a
newer run of the same name cancels the older one (the newest input supersedes unfinished work;
the engine drops computations nobody waits for).  Results reach the document only through
:meth:`SessionJobs.apply`, on the document's next tick with its lock held (one message to the
browser), and only while the job is current and the session open.  Nothing starts before the
browser has connected (:meth:`SessionJobs.connected`), and :meth:`SessionJobs.close` (the session
was destroyed: tab closed, reload, a plain GET whose page never connected) cancels every job.

Work on the document that no input waits for (a fresh page's remaining views) goes through
:meth:`SessionJobs.apply_deferred`: one queue per server process runs it one session at a time,
while no session's input is being served (:func:`note_input`), so that inputs never wait behind
it for more than one item."""

from __future__ import annotations

import asyncio
import logging
import math
import time
import traceback
import weakref
from collections import deque
from collections.abc import Awaitable, Callable
from typing import Any

from panel.io.state import set_curdoc

from .trace import trace

log = logging.getLogger("app")

#: pause (s) of the deferred queue after each item: a fresh page's remaining views cost the event
#: loop ~150 ms; thirty pages opened at once would otherwise hold it ~4.5 s in one stretch, and a
#: key press in any session then waits behind them all
DEFERRED_PAUSE = 0.05
#: the queue waits until no session has had an input for this long (s) ...
DEFERRED_QUIET = 0.4
#: ... but an item waits at most this long (s) after it was queued
DEFERRED_MAX_WAIT = 10.0

_last_input = -math.inf


def note_input() -> None:
    """A session received an input (a slider, a key): deferred work waits for a quiet moment."""
    global _last_input
    _last_input = time.monotonic()


def idle(quiet: float) -> bool:
    """No session of this process has had an input for ``quiet`` (s), and no deferred work waits."""
    if time.monotonic() - _last_input < quiet:
        return False
    try:
        queue = _DEFERRED.get(asyncio.get_running_loop())
    except RuntimeError:
        queue = None
    return queue is None or not queue.items


class SessionJobs:
    def __init__(self, doc: Any = None) -> None:
        self.doc = doc
        self.closed = False
        self.is_connected = False
        self._tasks: dict[str, asyncio.Task] = {}
        self._generation: dict[str, int] = {}
        self._waiting: dict[str, tuple[Callable[..., Awaitable], tuple]] = {}
        self.on_error: Callable[[str, str], None] | None = None  # (job name, message), on the document

    # ---- life cycle ----------------------------------------------------------------------------
    def connected(self) -> None:
        """The browser is connected: start the jobs asked for before."""
        if self.closed or self.is_connected:
            return
        self.is_connected = True
        waiting, self._waiting = self._waiting, {}
        for name, (fn, args) in waiting.items():
            self.run(name, fn, *args)

    def close(self) -> None:
        """The session ended: cancel every job; nothing more is applied."""
        self.closed = True
        self._waiting.clear()
        for task in self._tasks.values():
            task.cancel()
        self._tasks.clear()

    # ---- jobs ----------------------------------------------------------------------------------
    def run(self, name: str, fn: Callable[..., Awaitable], *args: Any) -> None:
        """Start ``await fn(*args)`` as job ``name``, cancelling the previous one of that name."""
        if self.closed:
            return
        if not self.is_connected:
            self._waiting[name] = (fn, args)
            return
        self.cancel(name)
        gen = self._generation[name] = self._generation.get(name, 0) + 1
        task = asyncio.ensure_future(self._guard(name, gen, fn, args))
        self._tasks[name] = task

    def cancel(self, name: str) -> None:
        self._waiting.pop(name, None)
        task = self._tasks.pop(name, None)
        if task is not None:
            task.cancel()
        self._generation[name] = self._generation.get(name, 0) + 1

    def running(self, name: str) -> bool:
        task = self._tasks.get(name)
        return (task is not None and not task.done()) or name in self._waiting

    def apply_deferred(self, name: str, fn: Callable, *args: Any) -> None:
        """:meth:`apply` ``fn(*args)`` (never stale) through the process-wide deferred queue: after
        the deferred work of the sessions before this one, each followed by :data:`DEFERRED_PAUSE`.
        Called on the event loop (a document callback); at once when there is no server session."""
        doc = self.doc
        if self.closed:
            return
        if doc is None or doc.session_context is None:
            self.apply(name, None, fn, *args)
            return
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:   # not on the event loop: no queue to join
            self.apply(name, None, fn, *args)
            return
        queue = _DEFERRED.setdefault(loop, _DeferredQueue())
        queue.items.append((self, name, fn, args, time.monotonic()))
        if queue.task is None or queue.task.done():
            queue.task = loop.create_task(queue.drain())

    async def flush(self, timeout: float = 2.0) -> None:
        """Wait until the document updates scheduled so far (:meth:`apply`) have run."""
        doc = self.doc
        if self.closed or doc is None or doc.session_context is None:
            return
        done = asyncio.get_running_loop().create_future()
        try:
            doc.add_next_tick_callback(lambda: done.done() or done.set_result(None))
        except Exception:  # noqa: BLE001 - the session is being destroyed
            return
        try:
            await asyncio.wait_for(done, timeout)
        except TimeoutError:
            pass

    async def settled(self, name: str, timeout: float) -> None:
        """Wait until job ``name`` has finished, at most ``timeout`` s; never cancels it."""
        task = self._tasks.get(name)
        if task is None or task.done():
            return
        try:
            await asyncio.wait_for(asyncio.shield(task), timeout)
        except (TimeoutError, asyncio.CancelledError):
            if asyncio.current_task() is not None and asyncio.current_task().cancelling():
                raise

    def current(self, name: str) -> int:
        """The generation of job ``name``: a job passes it to :meth:`apply` to be dropped once stale."""
        return self._generation.get(name, 0)

    async def _guard(self, name: str, gen: int, fn: Callable[..., Awaitable], args: tuple) -> None:
        try:
            await fn(*args)
        except asyncio.CancelledError:
            trace(f"{name}: cancelled")
        except Exception as exc:  # noqa: BLE001 - reported on the page, never a traceback in the log
            message = f"{type(exc).__name__}: {exc}"
            log.warning("%s job failed: %s", name, message)  # one line; the page says it too
            if self.on_error is not None:
                self.apply(name, gen, self.on_error, name, message)
        finally:
            if self._tasks.get(name) is not None and self._generation.get(name) == gen:
                self._tasks.pop(name, None)

    @property
    def served(self) -> bool:
        """A server session's document (else :meth:`apply` and :meth:`apply_later` run at once)."""
        doc = self.doc
        return not self.closed and doc is not None and doc.session_context is not None

    def apply_later(self, delay_s: float, fn: Callable, *args: Any) -> None:
        """:meth:`apply` ``fn(*args)`` (never stale) ``delay_s`` seconds from now, in a message of
        its own (a document timeout callback); at once when there is no server session."""
        if not self.served:
            self.apply("later", None, fn, *args)   # (nothing when closed)
            return
        try:
            self.doc.add_timeout_callback(lambda: self.apply("later", None, fn, *args), int(1e3 * delay_s))
        except Exception:  # noqa: BLE001 - the session is being destroyed
            self.close()

    def apply(self, name: str, gen: int | None, fn: Callable, *args: Any) -> None:
        """Run ``fn(*args)`` on the document (next tick, lock held, one message), unless job ``name``
        has been superseded since generation ``gen`` (None: never stale) or the session closed."""

        def run() -> None:
            if self.closed or (gen is not None and self._generation.get(name) != gen):
                return
            import panel as pn

            try:
                with set_curdoc(doc), pn.io.hold(doc):
                    fn(*args)
            except Exception:  # noqa: BLE001 - one view failing must not take the session down
                if not self.closed:
                    log.warning("update failed: %s", traceback.format_exc())

        if self.closed:
            return
        doc = self.doc
        if doc is None or doc.session_context is None:
            run()
            return
        try:
            doc.add_next_tick_callback(run)
        except Exception:  # noqa: BLE001 - the session is being destroyed
            self.close()


class _DeferredQueue:
    """The deferred items of one event loop (one server process), applied one at a time."""

    def __init__(self) -> None:
        self.items: deque[tuple[SessionJobs, str, Callable, tuple, float]] = deque()
        self.task: asyncio.Task | None = None

    async def drain(self) -> None:
        """Each item on its document's next tick, once no input came for :data:`DEFERRED_QUIET`
        (or it has waited :data:`DEFERRED_MAX_WAIT`), then :data:`DEFERRED_PAUSE`."""
        while self.items:
            jobs, name, fn, args, queued = self.items[0]
            now = time.monotonic()
            if now - _last_input < DEFERRED_QUIET and now - queued < DEFERRED_MAX_WAIT:
                await asyncio.sleep(DEFERRED_PAUSE)
                continue
            self.items.popleft()
            if jobs.closed:
                continue
            try:
                jobs.apply(name, None, fn, *args)
                await jobs.flush()
            except Exception:  # noqa: BLE001 - one session's failure must not stop the queue
                log.warning("deferred update failed: %s", traceback.format_exc())
            await asyncio.sleep(DEFERRED_PAUSE)


#: per event loop (a test may run several, one after another)
_DEFERRED: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, _DeferredQueue] = weakref.WeakKeyDictionary()
