"""Memory of the forked server processes: an idle process whose memory has grown is replaced.

Building a page allocates ~10^5 Python objects.  When the sessions close, they are all freed (a
tracemalloc check finds a few kB still alive after 45 pages), yet the process keeps the memory: a
few long-lived objects pin CPython's 1 MiB arenas.  Fifteen sessions at once left a server process
50 MB above its start for good.  As uWSGI's ``reload-on-rss`` does, a server process that has had
no session for a while and has grown by more than :data:`GROWTH_MB` exits; tornado's supervisor
(the parent of ``--procs`` processes) forks a fresh one from its own small image.  It never exits
while a session is open, it stops accepting first (new connections wait in the listening socket's
backlog for the other processes), and processes are staggered so that not all recycle at once."""

from __future__ import annotations

import logging
import os
import sys
import time

import psutil

log = logging.getLogger("app")

GROWTH_MB = 12.0      # MB above the process's memory at rest that trigger a recycle when idle
GROWTH_FRACTION = 0.10  # ... or this fraction of it, whichever is larger
IDLE_S = 10.0         # s without any session before a process may recycle (times 1 + its task id)
EXIT_STATUS = 75      # a non-zero status: tornado's supervisor restarts the process


def rss_mb() -> float:
    return psutil.Process().memory_info().rss / 2**20


def allow_restarts() -> None:
    """Let tornado's supervisor restart recycled processes without end (it gives up, and exits,
    after 100 restarts by default).  Call before the server forks."""
    from tornado import process

    fork = process.fork_processes

    def fork_processes(num_processes, max_restarts=None):
        return fork(num_processes, sys.maxsize if max_restarts is None else max_restarts)

    process.fork_processes = fork_processes


class Recycler:
    """Periodic check (:meth:`check`) of one forked server process; :meth:`at_rest` records its
    memory once it has started (after the warm-up)."""

    def __init__(self, server, task: int = 0, growth_mb: float = GROWTH_MB,
                 fraction: float = GROWTH_FRACTION, idle_s: float = IDLE_S) -> None:
        self.server = server
        self.idle_s = idle_s * (1 + task)
        self.growth_mb, self.fraction = growth_mb, fraction
        self.rest: float | None = None
        self.idle_since: float | None = None
        self.stopping = False

    def at_rest(self) -> None:
        self.rest = rss_mb()

    def connected(self) -> bool:
        """Whether a browser is connected to a session of this process (a session of a plain GET,
        or of a closed tab not yet discarded, has no connection: the next process serves it as well,
        since a session is created from its token where its websocket arrives)."""
        return any(s.connection_count for s in self.server.get_sessions())

    def limit(self) -> float:
        return self.rest + max(self.growth_mb, self.fraction * self.rest)

    def check(self) -> None:
        """Recycle once no browser has been connected, and the memory above the limit, for
        ``idle_s`` (which grows with the task id: the processes go one after the other)."""
        if self.rest is None or self.stopping:
            return
        rss = rss_mb()
        if rss <= self.limit() or self.connected():
            self.idle_since = None
            return
        now = time.monotonic()
        if self.idle_since is None:
            self.idle_since = now
        if now - self.idle_since < self.idle_s:
            return
        log.warning("server process %d: %.0f MB after its sessions closed (%.0f MB at rest): recycled",
                    os.getpid(), rss, self.rest)
        self.stopping = True
        self.server._http.stop()  # noqa: SLF001 - this process accepts no new connection
        self.server.io_loop.call_later(1.0, self._exit)

    def _exit(self) -> None:
        if self.connected():  # accepted just before the stop: wait until it is over
            self.server.io_loop.call_later(1.0, self._exit)
            return
        logging.shutdown()
        os._exit(EXIT_STATUS)
