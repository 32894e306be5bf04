"""A time budget for one computation, checked by the solver between determinant evaluations.

A server gives every request a limit (``with time_limit(30): find_modes(...)``); the solver calls
:func:`check` before each evaluation of det M, so a search that would run for minutes (very large
n, pathological parameters) stops with :class:`ComputationTimeout` instead.  Per thread: a worker
thread's budget does not affect any other thread."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

_local = threading.local()


class ComputationTimeout(RuntimeError):
    """A computation ran past its time limit (the message says which limit)."""


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Inside the block, :func:`check` raises once ``seconds`` (wall clock) have passed.
    ``None`` or ``inf``: no limit.  Nested limits: the earlier deadline wins."""
    outer = getattr(_local, "deadline", None)
    if seconds is None or seconds == float("inf"):
        yield
        return
    if seconds <= 0:
        raise ValueError(f"time limit must be positive (got {seconds!r} s)")
    deadline = time.monotonic() + seconds
    _local.deadline = outer if outer is not None and outer[0] <= deadline else (deadline, seconds)
    try:
        yield
    finally:
        _local.deadline = outer


def check() -> None:
    """Raise :class:`ComputationTimeout` when the current thread's time limit has passed."""
    limit = getattr(_local, "deadline", None)
    if limit is not None and time.monotonic() > limit[0]:
        raise ComputationTimeout(f"computation stopped at its time limit of {limit[1]:g} s")
