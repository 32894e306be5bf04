"""One BLAS thread for the solver's small dense matrices (<= a few hundred rows).

Multithreaded BLAS gains nothing at these sizes and, on a loaded machine, makes every product and
factorisation several times slower.  The limit applies inside the ``with`` block only.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

from threadpoolctl import ThreadpoolController

F = TypeVar("F", bound=Callable)


_lock = threading.Lock()
_users = 0
_saved = None
_controller: tuple[int, ThreadpoolController] | None = None


def _blas_controller() -> ThreadpoolController:
    """A controller of the BLAS libraries loaded so far.  Building one reads /proc/self/maps
    (0.6 ms, a tenth of a warm-started root), so it is kept until a module is imported (a new
    extension may have loaded another BLAS)."""
    global _controller
    if _controller is None or _controller[0] != len(sys.modules):
        _controller = (len(sys.modules), ThreadpoolController())
    return _controller[1]


def _already_single() -> bool:
    """Every loaded BLAS runs one thread already (e.g. OPENBLAS_NUM_THREADS=1): no limit to set."""
    return all(lib.num_threads == 1 for lib in _blas_controller().lib_controllers
               if lib.user_api == "blas")


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """One BLAS thread while any caller, in any thread, is inside; restored when the last leaves
    (a per-call limit would let one thread's exit undo another's)."""
    global _users, _saved
    with _lock:
        if _users == 0 and not _already_single():
            _saved = _blas_controller().limit(limits=1, user_api="blas")
        _users += 1
    try:
        yield
    finally:
        with _lock:
            _users -= 1
            if _users == 0 and _saved is not None:
                _saved.restore_original_limits()
                _saved = None


def single_threaded(fn: F) -> F:
    """Decorator: run ``fn`` with one BLAS thread."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with single_threaded_blas():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
