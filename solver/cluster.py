"""Dask distributed as the compute engine of batch tools and the explorer (optional: ``[cluster]``).

``scheduler`` is the address of an existing cluster (``tcp://host:8786``, as ``dask scheduler``
prints), or ``local`` / None for an embedded :class:`distributed.LocalCluster` with one
single-threaded worker process per core (the solver's matrices are small: processes, not threads,
and one BLAS thread each).  The environment variable ``MICRODISK_SCHEDULER`` gives the default
address (how a container is pointed at a department's cluster)."""

from __future__ import annotations

import logging
import os
from typing import Any

ENV_SCHEDULER = "MICRODISK_SCHEDULER"
#: environment of the embedded cluster's worker processes: one BLAS thread, off-screen VTK by EGL
WORKER_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VTK_DEFAULT_OPENGL_WINDOW": "vtkEGLRenderWindow",
}


def scheduler_address(scheduler: str | None = None) -> str | None:
    """The cluster to use: ``scheduler``, else $MICRODISK_SCHEDULER; None (or 'local') = embedded."""
    address = scheduler or os.environ.get(ENV_SCHEDULER, "") or None
    return None if address in (None, "local") else address


def default_workers() -> int:
    """One worker per core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def local_cluster(workers: int | None = None, asynchronous: bool = False) -> Any:
    """An embedded cluster of ``workers`` single-threaded worker processes (default: one per core).

    The scheduler queues every task it cannot start at once (``worker-saturation`` 1.0), so task
    priorities decide what runs next, not the order in which tasks reached a worker."""
    import dask
    from distributed import LocalCluster

    for key, value in WORKER_ENV.items():  # inherited by the worker processes
        os.environ.setdefault(key, value)
    dask.config.set({"distributed.scheduler.worker-saturation": 1.0})
    cluster = LocalCluster(
        n_workers=workers or default_workers(),
        threads_per_worker=1,
        processes=True,
        dashboard_address="127.0.0.1:0",  # the scheduler's HTTP routes: loopback only, any free port
        scheduler_kwargs={"dashboard": False},
        silence_logs=logging.WARNING,
        asynchronous=asynchronous,
    )
    logging.getLogger("distributed").setLevel(logging.WARNING)
    return cluster


def connect(scheduler: str | None = None, workers: int | None = None) -> Any:
    """A synchronous :class:`distributed.Client`: to ``scheduler`` (or $MICRODISK_SCHEDULER), else
    to a new embedded cluster, which closes with the client."""
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError("Dask distributed is not installed: pip install 'microdisk[cluster]'") from exc
    address = scheduler_address(scheduler)
    if address is not None:
        return Client(address)
    cluster = local_cluster(workers)
    client = Client(cluster)
    client._microdisk_cluster = cluster  # keep it alive with the client  # noqa: SLF001
    return client


def close(client: Any) -> None:
    """Close a client from :func:`connect` and its embedded cluster, if any."""
    cluster = getattr(client, "_microdisk_cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()
