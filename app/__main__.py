"""``python -m app``: serve the explorer (default http://127.0.0.1:5006)."""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
# The solver's matrices are small: threaded BLAS only adds contention (3-4x slower on 2 cores).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def create_app(gl_message: str | None = None):
    """A new page for one browser session."""
    import panel as pn

    from .session import Explorer

    args = {
        k: (v[-1].decode("utf-8", "replace") if isinstance(v[-1], bytes) else str(v[-1]))
        for k, v in (pn.state.session_args or {}).items()
        if v
    }
    ex = Explorer(args, gl_message)
    return pn.template.FastListTemplate(
        title="microdisk explorer: micro-ring in viscous fluid",
        sidebar=ex.sidebar,
        main=ex.main,
        sidebar_width=330,
        accent="#1f77b4",
        theme_toggle=False,
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="microdisk-explorer", description=__doc__)
    ap.add_argument("--port", type=int, default=5006)
    ap.add_argument("--address", default="127.0.0.1")
    ap.add_argument(
        "--allow-websocket-origin",
        action="append",
        default=None,
        help="host[:port] allowed to open the websocket (repeatable; default: "
        "$MICRODISK_ALLOW_WEBSOCKET_ORIGIN, "
        "comma-separated, else the bound address)",
    )
    ap.add_argument("--show", action="store_true", help="open a browser")
    ap.add_argument("--no-3d", action="store_true", help="skip the GL probe and disable the 3-D view")
    a = ap.parse_args(argv)
    import panel as pn
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")  # also when numpy was imported before this module
    # The event loop shares the GIL with the solver threads; it gets it back after each socket call
    # only when the running thread's switch interval expires (default 5 ms): shorter, so that input
    # and updates are not delayed by a solve in progress.
    sys.setswitchinterval(0.001)
    from .gl import probe

    gl_message = "disabled by --no-3d" if a.no_3d else probe()
    from .warmup import warm_cache

    warm_cache()
    env_origins = [
        o.strip() for o in os.environ.get("MICRODISK_ALLOW_WEBSOCKET_ORIGIN", "").split(",") if o.strip()
    ]
    origins = (
        a.allow_websocket_origin
        or env_origins
        or [
            f"{a.address}:{a.port}",
            f"localhost:{a.port}",
            f"127.0.0.1:{a.port}",
        ]
    )
    print(
        f"microdisk explorer at http://{a.address}:{a.port}/"
        + (f"  (3-D: {gl_message})" if gl_message else ""),
        flush=True,
    )
    pn.serve(
        {"/": lambda: create_app(gl_message)},
        port=a.port,
        address=a.address,
        show=a.show,
        websocket_origin=origins,
        title="microdisk explorer",
        threaded=False,
    )


if __name__ == "__main__":
    main()
