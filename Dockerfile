# microdisk web explorer: docker build -t microdisk . && docker run -p 5006:5006 microdisk
FROM python:3.11-slim-bookworm

# Off-screen OpenGL (EGL + Mesa software rendering) for the PyVista 3-D view
RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libgl1-mesa-dri libgl1 libglx-mesa0 libxrender1 \
    && rm -rf /var/lib/apt/lists/*

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow \
    MICRODISK_ALLOW_WEBSOCKET_ORIGIN=localhost:5006

RUN useradd --create-home --uid 1000 microdisk
WORKDIR /home/microdisk/src
COPY --chown=microdisk pyproject.toml README.md ./
COPY --chown=microdisk solver ./solver
COPY --chown=microdisk app ./app
RUN pip install ".[app]"

USER microdisk
EXPOSE 5006
# Bound to all interfaces inside the container; the websocket origins (the host:port the browser uses)
# come from MICRODISK_ALLOW_WEBSOCKET_ORIGIN, comma-separated, e.g. "localhost:5006,myhost:8080".
CMD ["microdisk-explorer", "--address", "0.0.0.0", "--port", "5006"]
