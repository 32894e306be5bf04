# microdisk web explorer: docker build -t microdisk . && docker run -p 5006:5006 microdisk
FROM python:3.11-slim-bookworm

# Off-screen OpenGL (EGL + Mesa software rendering) for the PyVista 3-D view
RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libgl1-mesa-dri libgl1 libglx-mesa0 libxrender1 \
    && rm -rf /var/lib/apt/lists/*

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow \
    MICRODISK_ALLOW_WEBSOCKET_ORIGIN=localhost:5006 \
    MICRODISK_SCHEDULER= \
    MICRODISK_PROCS= \
    NUMBA_CACHE_DIR=/home/microdisk/.cache/numba

RUN useradd --create-home --uid 1000 microdisk
WORKDIR /home/microdisk/src
COPY --chown=microdisk pyproject.toml README.md ./
COPY --chown=microdisk solver ./solver
COPY --chown=microdisk app ./app
RUN pip install ".[app]"

USER microdisk
# compile the solver's numba kernels once, into NUMBA_CACHE_DIR (site-packages is
# read-only for this user), so that the first solve of a container does not wait ~5 s for them:
# the Bessel and series kernels (a rigid vessel), the transfer basis's (an elastic vessel's modes
# and its field inside the vessel: ~8 s more)
RUN python -m solver modes --case outer --vessel rigid --n 5 --count 1 > /dev/null \
    && python -m solver field --case both --vessel elastic --n 2 --grid 16 --out /tmp/warm.npz > /dev/null \
    && rm -f /tmp/warm.npz
EXPOSE 5006
# Solver work runs on Dask distributed: an embedded LocalCluster (one worker process per core of the
# container) unless MICRODISK_SCHEDULER names an existing scheduler, e.g. tcp://dask-scheduler:8786
# (its workers need microdisk installed: pip install ".[cluster]").  /health answers 503 without workers.
# The pages are served by MICRODISK_PROCS processes on port 5006 (empty: one per core, up to 2).
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:5006/health', timeout=4)"
# Bound to all interfaces inside the container; the websocket origins (the host:port the browser uses)
# come from MICRODISK_ALLOW_WEBSOCKET_ORIGIN, comma-separated, e.g. "localhost:5006,myhost:8080".
CMD ["microdisk-explorer", "--address", "0.0.0.0", "--port", "5006"]
