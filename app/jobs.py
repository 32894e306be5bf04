"""Background work for one session: the newest request wins, results go back on the document."""

from __future__ import annotations

import logging
import threading
import traceback
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import panel as pn
from panel.io.state import set_curdoc

log = logging.getLogger("app")
POOL = ThreadPoolExecutor(max_workers=4, thread_name_prefix="md-job")


class LatestJob:
    """Runs ``work(request, stale)`` off the event loop; requests arriving while it runs replace each
    other (only the newest is computed next) and ``stale()`` tells ``work`` it was superseded.
    ``apply(request, result)`` runs on the session's document; ``fail(request, message)`` on errors."""

    def __init__(
        self,
        work: Callable[[Any, Callable[[], bool]], Any],
        apply: Callable[[Any, Any], None],
        fail: Callable[[Any, str], None],
    ) -> None:
        self.work, self.apply, self.fail = work, apply, fail
        self._lock = threading.Lock()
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
        POOL.submit(self._loop)

    def cancel(self) -> None:
        with self._lock:
            self.cancelled = True
            self._has_pending = False

    def stale(self) -> bool:
        return self._has_pending or self.cancelled

    @property
    def busy(self) -> bool:
        return self._running

    def _loop(self) -> None:
        while True:
            with self._lock:
                if not self._has_pending:
                    self._running = False
                    return
                request, self._has_pending = self._pending, False
            try:
                result = self.work(request, self.stale)
            except Exception as exc:  # noqa: BLE001 - reported on the page, never a traceback
                log.warning("job failed: %s", traceback.format_exc())
                self._schedule(self.fail, request, f"{type(exc).__name__}: {exc}")
                continue
            if result is not None:
                self._schedule(self.apply, request, result)

    def _schedule(self, fn: Callable, *args: Any) -> None:
        doc = self.doc

        def run() -> None:
            with set_curdoc(doc):
                try:
                    fn(*args)
                except Exception:  # noqa: BLE001
                    log.warning("update failed: %s", traceback.format_exc())

        if doc is None or doc.session_context is None:
            run()
        else:
            try:
                doc.add_next_tick_callback(run)
            except Exception:  # noqa: BLE001 - session closed
                pass
