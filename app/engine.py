"""The compute engine of the explorer: Dask distributed workers for every session's solver work.

One :class:`Engine` per server process.  By default it starts an embedded ``LocalCluster`` (one
single-threaded worker process per core, :func:`solver.cluster.local_cluster`); ``--scheduler
ADDRESS`` or ``$MICRODISK_SCHEDULER`` points it at an existing cluster instead, whose workers have
microdisk installed.  The server's event loop only waits for results (an asynchronous client on
that loop), so no solver work holds its GIL.

- **Shared results.**  Each unit of work has a key made of its inputs; finished results are kept in
  one cache for every session (small ones by count, large ones, fields and 3-D frames, while used
  recently), and a computation in flight is shared: a second session asking for the same key waits
  for the same Dask future.  The default page costs one computation for the whole class.
- **Priorities.**  ``FOREGROUND`` work (the lowest roots after an input, the visible field) goes
  before any ``BACKGROUND`` work (higher roots, sweeps, 3-D frames); background work of one request
  is ranked (``priority=BACKGROUND - rank``) so every session's first background unit comes before
  anyone's second.  The scheduler holds queued tasks itself (``worker-saturation`` 1.0), so a new
  foreground task starts on the next free worker.
- **A fast lane.**  Foreground work (``priority >= LANE_PRIORITY``) goes to a worker's
  :class:`Lane`, a Dask actor that the client calls directly, when this server process has one that
  is idle: no scheduler hop (a small task's round trip ~4 ms instead of ~9 ms idle and 20-30 ms
  beside a busy server), and it runs at once beside whatever background task holds the worker's
  thread, instead of after it.  Busy lanes, or none: the scheduler's queue as above.
- **Cancellation.**  A future is reference-counted by the requests waiting for it; when none waits
  (superseded input, closed tab) it is released, which drops it from the scheduler's queue.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import gc
import hashlib
import logging
import os
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from typing import Any

from distributed import WorkerPlugin

from solver.cluster import default_workers, local_cluster, scheduler_address

from .limits import DEFAULT, Limits
from .trace import trace

log = logging.getLogger("app")
PLUGIN_NAME = "microdisk-worker"
FOREGROUND, BACKGROUND = 100, 0
#: work at this priority or above may take an idle :class:`Lane` (a drag's solves are FOREGROUND - 1)
LANE_PRIORITY = FOREGROUND - 1
RELEASE_DELAY = 0.05   # s: a key given up by one request may be taken by its successor meanwhile
LARGE = 64 * 1024      # bytes: results above this are kept only while used recently
LARGE_IDLE = 30.0      # s: a large result unused this long is dropped (a looping 3-D player, 24 frames
#                        at 0.7 s, comes back to each frame within 17 s)
LARGE_BUDGET = 32 * 2**20  # bytes of large results kept at most
SMALL_KEPT = 20000     # small results (root sets) kept at most
WORKER_IDLE_S = 20.0   # s: a worker that ran nothing this long drops its mode shapes, returns memory


#: a cached result or a warm start of up to this many more roots serves a request (their lowest
#: are the same roots)
MORE_ROOTS = 3


def work_key(kind: str, *inputs: Any) -> str:
    """A Dask key for a unit of work: its kind and a digest of its inputs (their exact repr)."""
    return f"{kind}-" + hashlib.sha1(repr(inputs).encode()).hexdigest()[:20]


def _size(result: Any) -> int:
    """Rough size in bytes of a result (arrays and bytes counted, the rest nominal)."""
    if isinstance(result, bytes | bytearray):
        return len(result)
    if isinstance(result, dict):
        return sum(_size(v) for v in result.values()) + 256
    if isinstance(result, list | tuple):
        return sum(_size(v) for v in result) + 64
    nbytes = getattr(result, "nbytes", None)
    return int(nbytes) if isinstance(nbytes, int) else 512


class ResultCache:
    """Results by key: small ones LRU by count, large ones LRU by bytes and dropped when idle."""

    def __init__(self, small: int = SMALL_KEPT, budget: int = LARGE_BUDGET, idle: float = LARGE_IDLE):
        self.small: OrderedDict[str, Any] = OrderedDict()
        self.large: OrderedDict[str, tuple[Any, int, float]] = OrderedDict()
        self.small_max, self.budget, self.idle = small, budget, idle
        self.large_bytes = 0

    def get(self, key: str) -> Any:
        if key in self.small:
            self.small.move_to_end(key)
            return self.small[key]
        if key in self.large:
            value, size, _ = self.large.pop(key)
            self.large[key] = (value, size, time.monotonic())
            return value
        return None

    def __contains__(self, key: str) -> bool:
        return key in self.small or key in self.large

    def put(self, key: str, value: Any) -> None:
        size = _size(value)
        if size < LARGE:
            self.small[key] = value
            self.small.move_to_end(key)
            while len(self.small) > self.small_max:
                self.small.popitem(last=False)
            return
        if key in self.large:
            self.large_bytes -= self.large.pop(key)[1]
        self.large[key] = (value, size, time.monotonic())
        self.large_bytes += size
        while self.large_bytes > self.budget and self.large:
            self.large_bytes -= self.large.popitem(last=False)[1][1]

    def expire(self) -> int:
        """Drop large results idle longer than ``idle`` seconds; returns how many."""
        now, dropped = time.monotonic(), 0
        while self.large:
            key, (_, size, used) = next(iter(self.large.items()))
            if now - used <= self.idle:
                break
            del self.large[key]
            self.large_bytes -= size
            dropped += 1
        return dropped

    def clear(self) -> None:
        self.small.clear()
        self.large.clear()
        self.large_bytes = 0


def release_memory() -> None:
    """Collect garbage and give freed heap back to the system (glibc ``malloc_trim``)."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


#: glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: the heap a field task keeps while it runs (:func:`roomy_heap`)
ROOMY_MMAP, ROOMY_TRIM = 32 << 20, 64 << 20


@contextlib.contextmanager
def roomy_heap() -> Iterator[None]:
    """While inside: arrays up to 32 MB come from the heap and freed memory stays there for reuse.

    Dask starts its workers with MALLOC_TRIM_THRESHOLD_ = 64 kB, which turns off glibc's dynamic
    mmap threshold: every array above 128 kB (a field grid of 160 x 160 complex values is 400 kB)
    is then a fresh mmap, page-faulted in on first touch, and the default view's field took 38.6 ms
    in a worker against 17.8 ms in a plain process.  Set for the whole worker (its environment),
    the same thresholds made the load benchmark's steps slower, so they hold only during a field's
    computation; outside a process so started (no MALLOC_TRIM_THRESHOLD_), nothing changes.  The
    thresholds are the process's: with a lane call beside a task, the first to leave restores them
    while the other runs (which is then slower, never wrong)."""
    trim = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    libc = _libc() if trim is not None else None
    if libc is None:
        yield
        return
    libc.mallopt(_M_MMAP_THRESHOLD, ROOMY_MMAP)
    libc.mallopt(_M_TRIM_THRESHOLD, ROOMY_TRIM)
    try:
        yield
    finally:
        libc.mallopt(_M_MMAP_THRESHOLD, int(os.environ.get("MALLOC_MMAP_THRESHOLD_", 128 << 10)))
        libc.mallopt(_M_TRIM_THRESHOLD, int(trim))


def _libc():
    try:
        libc = ctypes.CDLL("libc.so.6")
        return libc if hasattr(libc, "mallopt") else None
    except OSError:  # not glibc
        return None


class WorkerSetup(WorkerPlugin):
    """Dask worker plugin, on every worker present and future: :func:`app.tasks.preload` at the
    start, and :func:`app.tasks.rest` once the worker has run nothing for ``idle_s`` seconds (its
    memory goes back to what it was at rest, as the server processes' does)."""

    def __init__(self, idle_s: float = WORKER_IDLE_S) -> None:
        self.idle_s = idle_s
        self.last = 0.0
        self.rested = True

    def setup(self, worker) -> None:
        from tornado.ioloop import PeriodicCallback

        from .tasks import preload

        preload()
        self.last, self.rested = time.monotonic(), True
        callback = PeriodicCallback(self._check, 1000 * min(5.0, self.idle_s))
        worker.periodic_callbacks["microdisk-rest"] = callback
        callback.start()

    def transition(self, key, start, finish, **kwargs) -> None:
        self.touch()

    def touch(self) -> None:
        """The worker ran something (a task's transition, or a :class:`Lane` call)."""
        self.last, self.rested = time.monotonic(), False

    def _check(self) -> None:
        if not self.rested and time.monotonic() - self.last > self.idle_s:
            from .tasks import rest

            rest()
            self.rested = True


class Lane:
    """A Dask actor on one worker: the fast lane of foreground units of work (:class:`Engine`).

    ``run(fn, args)`` runs in the worker's actor thread, beside its task thread (the two share the
    core: a foreground call does not wait for a running background task).  It returns (True,
    result) or (False, the exception ``fn`` raised), so that an exception from the call itself
    means the lane is gone (worker lost), never the work's own failure."""

    def run(self, fn: Callable, args: tuple) -> tuple[bool, Any]:
        try:
            from distributed import get_worker

            plugin = get_worker().plugins.get(PLUGIN_NAME)
            if plugin is not None:
                plugin.touch()   # the worker does not rest while its lane is in use
        except (ImportError, ValueError):
            pass
        try:
            return True, fn(*args)
        except Exception as exc:  # noqa: BLE001 - returned: the caller raises it
            return False, exc


class _LaneSlot:
    """This server process's :class:`Lane` on one worker: the actor and its calls in progress."""

    __slots__ = ("actor", "address", "busy", "future")

    def __init__(self, address: str, future: Any, actor: Any) -> None:
        self.address, self.future, self.actor, self.busy = address, future, actor, 0


class _InFlight:
    """One submitted computation: its Dask future, the task that fetches its result (never
    cancelled by a request: see :meth:`Engine.compute`) and the number of requests waiting."""

    __slots__ = ("fetch", "future", "priority", "refs")

    def __init__(self, future: Any, priority: int, fetch: asyncio.Task) -> None:
        self.future, self.priority, self.fetch, self.refs = future, priority, fetch, 0

    def done(self) -> bool:
        """Finished (a lane call, without a Dask future, when its fetch is)."""
        return (self.future or self.fetch).done()


def _retrieved(task: asyncio.Task) -> None:
    """Done callback: a fetch nobody waits for any more must not log 'exception never retrieved'."""
    if not task.cancelled():
        task.exception()


class Engine:
    """Dask client, shared result cache and shared futures of one server process."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None,
                 limits: Limits = DEFAULT) -> None:
        self.address = scheduler_address(scheduler)
        self.workers = workers or default_workers()
        self.limits = limits
        self.cluster: Any = None
        self.owns_cluster = True   # False in a forked server process (:meth:`forked`)
        self.client: Any = None
        self._seen_workers = 0
        self.cache = ResultCache()
        self.guesses: OrderedDict[tuple, list[complex]] = OrderedDict()  # warm starts per configuration
        self._inflight: dict[str, _InFlight] = {}
        self._connecting: asyncio.Future | None = None
        self._lanes: dict[str, _LaneSlot] = {}   # worker address -> this process's lane there
        self._opening: asyncio.Future | None = None
        self.submitted = 0    # units of work started (through the scheduler or a lane)
        self.lane_calls = 0   # of which through a lane
        self.sessions_ended = 0

    # ---- life cycle ----------------------------------------------------------------------------
    def start(self) -> str:
        """Start the embedded cluster (unless a scheduler address was given); returns the address.
        Call before the server's event loop runs (the cluster has its own thread and processes)."""
        if self.address is None:
            self.cluster = local_cluster(self.workers)
            self.address = self.cluster.scheduler_address
        return self.address

    async def connect(self) -> Any:
        """The asynchronous client on the running event loop (connects once)."""
        if self.client is not None:
            return self.client
        if self._connecting is None:
            self._connecting = asyncio.ensure_future(self._connect())
        return await asyncio.shield(self._connecting)

    async def _connect(self) -> Any:
        from distributed import Client

        if self.address is None:
            self.start()
        self.client = await Client(self.address, asynchronous=True)
        self._lanes.clear()   # a previous client's lanes went with it
        log.info("compute engine: %s", self.address)
        try:
            await self.client.register_plugin(WorkerSetup(), name=PLUGIN_NAME)
        except Exception as exc:  # noqa: BLE001 - only the first field of a worker is slower
            log.warning("worker preload failed: %s", exc)
        await self.health()   # the number of workers
        await self.open_lanes()
        return self.client

    async def open_lanes(self) -> int:
        """A :class:`Lane` on every worker that has none of this process's yet (and the lanes of
        workers gone closed); returns how many lanes there are.  A worker that cannot take one is
        simply left without (its work goes through the scheduler)."""
        if self.client is None:
            return 0
        if self._opening is None or self._opening.done():
            self._opening = asyncio.ensure_future(self._open_lanes())
        await asyncio.shield(self._opening)
        return len(self._lanes)

    async def _open_lanes(self) -> None:
        try:
            identity = await self.client.scheduler.identity(n_workers=-1)
            workers = list(identity.get("workers", {}))
            for gone in [w for w in self._lanes if w not in workers]:
                del self._lanes[gone]
            missing = [w for w in workers if w not in self._lanes]
            futures = [self.client.submit(Lane, actor=True, workers=[w], allow_other_workers=False,
                                          key=f"lane-{os.getpid()}-{w}-{time.monotonic_ns()}")
                       for w in missing]
            actors = await asyncio.wait_for(asyncio.gather(*futures, return_exceptions=True), 10.0)
        except Exception as exc:  # noqa: BLE001 - no lanes: the scheduler's queue serves
            log.warning("fast lanes not opened: %s", exc)
            return
        for w, future, actor in zip(missing, futures, actors):
            if isinstance(actor, BaseException):
                log.warning("no fast lane on %s: %s", w, actor)
            else:
                self._lanes[w] = _LaneSlot(w, future, actor)

    def _idle_lane(self, worker: str | None) -> _LaneSlot | None:
        """This process's idle lane: on ``worker`` when it has one (busy: none, the scheduler
        then finds that worker, whose caches the work uses), else any idle one."""
        if worker is not None and worker in self._lanes:
            lane = self._lanes[worker]
            return lane if lane.busy == 0 else None
        return next((lane for lane in self._lanes.values() if lane.busy == 0), None)

    def lanes(self) -> int:
        """Lanes open in this process."""
        return len(self._lanes)

    def describe(self) -> str:
        if self.cluster is None:
            return f"cluster at {self.address}"
        return f"embedded LocalCluster at {self.address}, {self.workers} workers"

    async def health(self) -> dict:
        """Engine state for ``/health``: ok while connected to a scheduler with workers."""
        workers = 0
        if self.client is not None:
            try:
                identity = await asyncio.wait_for(self.client.scheduler.identity(n_workers=-1), 3.0)
                workers = len(identity.get("workers", {}))
            except Exception:  # noqa: BLE001 - a lost scheduler is reported, not raised
                workers = 0
            self._seen_workers = workers
        return {"ok": workers > 0, "engine": self.describe(), "workers": workers,
                "in_flight": len(self._inflight), "cached_small": len(self.cache.small),
                "cached_large_mb": round(self.cache.large_bytes / 2**20, 1)}

    def forked(self) -> None:
        """In a server process forked after :meth:`start`: the embedded cluster belongs to the parent
        (this copy only describes it); this process connects to it as any client does."""
        if self.cluster is None:
            return
        from distributed.deploy.spec import SpecCluster

        SpecCluster._instances.discard(self.cluster)  # noqa: SLF001 - not closed at this copy's exit
        self.owns_cluster = False

    async def close(self) -> None:
        if self.client is not None:
            await self.client.close()
            self.client = None
        if self.cluster is not None and self.owns_cluster:
            self.cluster.close()
            self.cluster = None

    def housekeeping(self) -> None:
        """Periodic (from the server loop): drop idle large results and, after sessions ended or
        results were dropped, return the freed memory to the system."""
        if self.cache.expire() or self.sessions_ended:
            self.sessions_ended = 0
            release_memory()
        if self.client is not None and (self._opening is None or self._opening.done()):
            self._opening = asyncio.ensure_future(self._open_lanes())   # workers come and go

    def session_ended(self) -> None:
        """A session was destroyed: its documents' memory is given back at the next housekeeping."""
        self.sessions_ended += 1

    # ---- work ----------------------------------------------------------------------------------
    def cached(self, key: str) -> Any:
        return self.cache.get(key)

    async def compute(self, key: str, fn: Callable, *args: Any, priority: int = BACKGROUND,
                      worker: str | None = None) -> Any:
        """The result of ``fn(*args)`` (run on a worker), shared by key across sessions.  Cancelling
        the awaiting task gives the request up; the computation is dropped when nobody waits.
        ``worker``: the address of the worker to prefer (one whose caches hold what ``fn`` needs;
        another runs it if that one is gone or busy).

        Requests wait on the entry's fetch task through ``asyncio.shield``: a cancelled request must
        never cancel a coroutine inside Dask's gather, which other gathers may have attached to
        (a gather cancelled before it started would leave the client's batched gather broken for
        every later result)."""
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        for attempt in range(3):
            entry, slot = await self._entry(key, fn, args, priority, worker)
            entry.refs += 1
            try:
                return await asyncio.shield(entry.fetch)
            except asyncio.CancelledError:
                task = asyncio.current_task()
                if (task is not None and task.cancelling()) or attempt == 2:
                    raise  # this request was given up
                # the future was cancelled under us (scheduler restarted, key lost): submit again
                if self._inflight.get(slot) is entry:
                    del self._inflight[slot]
            finally:
                entry.refs -= 1
                if entry.refs <= 0:
                    asyncio.get_running_loop().call_later(RELEASE_DELAY, self._release, slot, entry)
        raise AssertionError("unreachable")  # pragma: no cover

    async def _entry(self, key: str, fn: Callable, args: tuple, priority: int,
                     worker: str | None = None) -> tuple[_InFlight, str]:
        """The in-flight computation of ``key`` (submitted now if there is none).  Queued at a lower
        priority than asked, a second copy is submitted at the higher one.  Every submission gets a
        Dask key of its own: a key released moments ago is never reused (the scheduler may still be
        forgetting it)."""
        client = self.client or await self.connect()
        entry = self._inflight.get(key)
        slot = key
        if entry is not None and entry.priority < priority and not entry.done():
            slot = f"{key}-p{priority}"
            entry = self._inflight.get(slot)
        lane = self._idle_lane(worker) if entry is None and priority >= LANE_PRIORITY else None
        if lane is not None:
            lane.busy += 1
            self.submitted += 1
            self.lane_calls += 1
            fetch = asyncio.ensure_future(self._fetch_lane(key, lane, fn, args, priority, worker))
            fetch.add_done_callback(_retrieved)
            entry = self._inflight[slot] = _InFlight(None, priority, fetch)
        elif entry is None:
            future = self._submit(client, slot, fn, args, priority, worker)
            fetch = asyncio.ensure_future(self._fetch(key, future))
            fetch.add_done_callback(_retrieved)
            entry = self._inflight[slot] = _InFlight(future, priority, fetch)
        return entry, slot

    def _submit(self, client: Any, slot: str, fn: Callable, args: tuple, priority: int,
                worker: str | None) -> Any:
        """``fn(*args)`` submitted through the scheduler under a Dask key of its own, on ``worker``
        when it can (another if it is gone or busy)."""
        self.submitted += 1
        where = {"workers": [worker], "allow_other_workers": True} if worker else {}
        return client.submit(fn, *args, key=f"{slot}-{self.submitted}", priority=priority, pure=False,
                             **where)

    async def _fetch_lane(self, key: str, lane: _LaneSlot, fn: Callable, args: tuple, priority: int,
                          worker: str | None) -> Any:
        """The result of ``fn(*args)`` from ``lane``, into the cache; the lane lost (its worker gone),
        it is closed and the work goes through the scheduler."""
        try:
            ok, result = await lane.actor.run(fn, args)
        except Exception as exc:  # noqa: BLE001 - the lane, not the work, failed
            log.warning("fast lane on %s lost (%s): through the scheduler", lane.address, exc)
            if self._lanes.get(lane.address) is lane:
                del self._lanes[lane.address]
            future = self._submit(self.client, key, fn, args, priority, worker)
            try:
                return await self._fetch(key, future)
            finally:
                future.release()
        finally:
            lane.busy -= 1
        if not ok:
            raise result
        self.cache.put(key, result)
        return result

    async def _fetch(self, key: str, future: Any) -> Any:
        """The result of ``future``, into the cache (also when its requests have gone meanwhile)."""
        result = await future
        self.cache.put(key, result)
        return result

    def _release(self, key: str, entry: _InFlight) -> None:
        """Drop a computation nobody waits for: queued or running, Dask forgets it now; finished,
        once its result is fetched (a fetch in progress is never interrupted)."""
        if entry.refs > 0 or self._inflight.get(key) is not entry:
            return
        del self._inflight[key]
        if entry.future is None:   # a lane call: nothing held in Dask
            return
        if entry.fetch.done() or not entry.future.done():
            entry.future.release()
        else:
            entry.fetch.add_done_callback(lambda _: entry.future.release())

    def pending(self) -> int:
        """Keys in flight (submitted, not yet released)."""
        return len(self._inflight)

    # ---- the solver's units of work ------------------------------------------------------------
    def modes_key(self, params, case: str, vessel: str, n: int, count: int) -> str:
        return work_key("modes", params, case, vessel, n, count)

    def cached_modes(self, params, case: str, vessel: str, n: int, count: int):
        """A cached root set with at least ``count`` roots, or None."""
        for c in range(count, count + MORE_ROOTS + 1):
            ms = self.cache.get(self.modes_key(params, case, vessel, n, c))
            if ms is not None:
                return ms
        return None

    def worker_count(self) -> int:
        """Workers of the cluster: the embedded cluster's size, or an existing cluster's as last
        reported (at connection and by :meth:`health`), at least 1."""
        if self.cluster is not None:
            return max(1, self.workers)
        return max(1, self._seen_workers)

    async def modes_many(self, params, case: str, vessel: str, ns, count: int, priority: int,
                         guesses: dict | None = None, tasks: int | None = None) -> dict:
        """Root sets of several n, n -> ModeSet (or the exception of that n), computed in ``tasks``
        tasks (default: one per worker) instead of one per n: a task costs ~7 ms of scheduling on
        this 2-core machine (11 empty tasks: 71-116 ms), a warm solve 5-25 ms."""
        from .tasks import solve_modes_many

        out: dict = {}
        todo = []
        for n in ns:
            hit = self.cached_modes(params, case, vessel, n, count)
            if hit is not None:
                out[n] = hit
            else:
                todo.append(n)
        if not todo:
            return out
        chunks = min(len(todo), tasks or self.worker_count())
        groups = [tuple(todo[i::chunks]) for i in range(chunks)]   # interleaved: similar costs
        given = guesses or {}
        t0 = time.perf_counter()
        results = await asyncio.gather(*(
            self.compute(work_key("modes-many", params, case, vessel, g, count), solve_modes_many,
                         params, case, vessel, g, count,
                         [given.get(n) or self.shared_guesses(case, vessel, n, count) for n in g],
                         self.limits.time_limit_s, priority=priority)
            for g in groups))
        trace(f"  modes n={','.join(map(str, todo))} count={count} in {chunks} task(s) "
              f"{1e3 * (time.perf_counter() - t0):.0f} ms")
        for g, res in zip(groups, results):
            for n, ms in zip(g, res):
                out[n] = ms
                if isinstance(ms, BaseException):
                    continue
                self.cache.put(self.modes_key(params, case, vessel, n, count), ms)
                if ms.certified:
                    self._remember(case, vessel, n, count, ms)
        return out

    def shared_guesses(self, case: str, vessel: str, n: int, count: int) -> list[complex] | None:
        """The warm start of (case, vessel, n) for ``count`` roots from any session's last certified
        solve: of the same count, else of a few more roots (their lowest are the same roots; the
        default page's roots are solved 3 per n at start-up, and a page's first request asks for 1,
        which then searched cold: 11 n in 170 ms against 74 ms warm, one worker)."""
        for c in range(count, count + MORE_ROOTS + 1):
            hit = self.guesses.get((case, vessel, n, c))
            if hit is not None:
                return hit
        return None

    def _remember(self, case: str, vessel: str, n: int, count: int, ms) -> None:
        """The last certified roots of a configuration: any session's next warm start."""
        config = (case, vessel, n, count)
        self.guesses[config] = ms.guesses()
        self.guesses.move_to_end(config)
        while len(self.guesses) > 512:
            self.guesses.popitem(last=False)

    async def modes(self, params, case: str, vessel: str, n: int, count: int, priority: int,
                    guesses: list[complex] | None = None):
        """The ``count`` lowest roots of (case, vessel, n), warm-started from ``guesses`` (a
        session's own previous roots) or else from the last certified solve of the same
        configuration by any session."""
        from .tasks import solve_modes

        hit = self.cached_modes(params, case, vessel, n, count)
        if hit is not None:
            return hit
        guesses = guesses or self.shared_guesses(case, vessel, n, count)
        t0 = time.perf_counter()
        ms = await self.compute(self.modes_key(params, case, vessel, n, count), solve_modes, params, case,
                                vessel, n, count, guesses, self.limits.time_limit_s, priority=priority)
        trace(f"  modes n={n} count={count} {1e3 * (time.perf_counter() - t0):.0f} ms")
        if ms.certified:
            self._remember(case, vessel, n, count, ms)
        return ms
