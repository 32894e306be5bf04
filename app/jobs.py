"""Background work for one session: the newest request wins, results go back on the document.

Priorities: a *foreground* job (the lowest roots after an input, the field of the selected mode)
makes *background* work (the higher roots, sweeps) pause between solver calls
(:func:`yield_to_foreground`), because on a small machine the threads compete for the GIL and the
cores; a foreground job also waits until its result has been applied to the document before it
lets background work resume, so the browser update is not slowed down either."""

from __future__ import annotations

import logging
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import panel as pn
from panel.io.state import set_curdoc

from .trace import trace

log = logging.getLogger("app")
POOL = ThreadPoolExecutor(max_workers=4, thread_name_prefix="md-job")
#: VTK's off-screen (EGL) context belongs to the thread that created it: all rendering on one thread
RENDER_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="md-render")
APPLY_WAIT = 2.0  # s: longest a foreground job waits for its result to be applied
FOREGROUND_WAIT = 5.0  # s: longest background work pauses for foreground work

_FG = threading.Condition()
_fg_count = 0


def _fg_enter() -> None:
    global _fg_count
    with _FG:
        _fg_count += 1


def _fg_exit() -> None:
    global _fg_count
    with _FG:
        _fg_count -= 1
        if _fg_count <= 0:
            _fg_count = 0
            _FG.notify_all()


def yield_to_foreground(timeout: float = FOREGROUND_WAIT) -> None:
    """Background work calls this between units of work: returns when no foreground job runs."""
    with _FG:
        if _fg_count:
            _FG.wait_for(lambda: _fg_count == 0, timeout)


class foreground:  # noqa: N801 - used as a context manager
    """Marks a stretch of work inside a job as foreground (e.g. the first phase of a spectrum)."""

    def __enter__(self) -> foreground:
        _fg_enter()
        return self

    def __exit__(self, *exc: Any) -> None:
        _fg_exit()


class LatestJob:
    """Runs ``work(request, stale)`` off the event loop; requests arriving while it runs replace each
    other (only the newest is computed next) and ``stale()`` tells ``work`` it was superseded.
    ``apply(request, result)`` runs on the session's document (held: one message to the browser);
    ``fail(request, message)`` on errors.  ``priority='foreground'`` pauses background work from
    submission until the result is applied.  ``supersedes(newer, running)`` (default: always True)
    may let a running request finish when the newer one would only repeat and extend it."""

    def __init__(
        self,
        work: Callable[[Any, Callable[[], bool]], Any],
        apply: Callable[[Any, Any], None],
        fail: Callable[[Any, str], None],
        priority: str = "background",
        supersedes: Callable[[Any, Any], bool] | None = None,
        pool: ThreadPoolExecutor | None = None,
    ) -> None:
        self.pool = pool or POOL
        self.work, self.apply, self.fail = work, apply, fail
        self.foreground = priority == "foreground"
        self.supersedes = supersedes  # (newer, running) -> False: the running request may finish first
        self._lock = threading.Lock()
        self._current: Any = None
        self._pending: Any = None
        self._has_pending = False
        self._running = False
        self.cancelled = False
        self.doc = pn.state.curdoc

    def submit(self, request: Any) -> None:
        with self._lock:
            self._pending, self._has_pending = request, True
            self.cancelled = False
            if self._running:
                return
            self._running = True
        if self.foreground:
            _fg_enter()  # at submission, so background work started meanwhile already waits
        self.pool.submit(self._loop)

    def cancel(self) -> None:
        with self._lock:
            self.cancelled = True
            self._has_pending = False

    def stale(self) -> bool:
        if self.cancelled:
            return True
        with self._lock:
            if not self._has_pending:
                return False
            return self.supersedes is None or self.supersedes(self._pending, self._current)

    @property
    def busy(self) -> bool:
        return self._running

    def _loop(self) -> None:
        try:
            while True:
                with self._lock:
                    if not self._has_pending:
                        self._running = False
                        return
                    request, self._has_pending = self._pending, False
                    self._current = request
                t0 = time.perf_counter()
                try:
                    result = self.work(request, self.stale)
                except Exception as exc:  # noqa: BLE001 - reported on the page, never a traceback
                    log.warning("job failed: %s", traceback.format_exc())
                    self._schedule(self.fail, request, f"{type(exc).__name__}: {exc}")
                    continue
                name = getattr(self.work, "__name__", "work")
                trace(f"{name}: work {1e3 * (time.perf_counter() - t0):.0f} ms"
                      + ("" if result is not None else " (nothing left to apply)"))
                if result is not None:
                    done = self._schedule(self.apply, request, result)
                    if self.foreground:
                        done.wait(APPLY_WAIT)
        finally:
            if self.foreground:
                _fg_exit()

    def _schedule(self, fn: Callable, *args: Any) -> threading.Event:
        """Run ``fn(*args)`` on the document's event loop (held); the event is set when it ran."""
        doc = self.doc
        queued = time.perf_counter()
        done = threading.Event()

        def run() -> None:
            t0 = time.perf_counter()
            try:
                with set_curdoc(doc), pn.io.hold(doc):
                    fn(*args)
            except Exception:  # noqa: BLE001
                log.warning("update failed: %s", traceback.format_exc())
            finally:
                done.set()
            trace(f"{getattr(fn, '__name__', fn)}: waited {1e3 * (t0 - queued):.0f} ms, "
                  f"ran {1e3 * (time.perf_counter() - t0):.0f} ms")

        if doc is None or doc.session_context is None:
            run()
        else:
            try:
                doc.add_next_tick_callback(run)
            except Exception:  # noqa: BLE001 - session closed
                done.set()
        return done
