"""``python -m app``: serve the explorer (default http://127.0.0.1:5006).

Solver work runs on Dask distributed (:mod:`app.engine`): an embedded LocalCluster by default,
``--scheduler ADDRESS`` (or $MICRODISK_SCHEDULER) for an existing cluster.  The pages themselves are
served by ``--procs`` processes sharing the port (Bokeh's ``num_procs``: forked after the cluster
has started, so all of them use the same workers)."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from dataclasses import fields
from pathlib import Path

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# Bokeh re-validates every model of a document whenever a session is created or pulled (7 % of the
# server's time with 30 sessions); the page is checked once in the tests instead
# (tests/test_app_session.py::test_page_models_pass_bokehs_integrity_checks).
os.environ.setdefault("BOKEH_VALIDATE_DOC", "false")
# every script and stylesheet from this server, none from a CDN: the page works without a network
os.environ.setdefault("BOKEH_RESOURCES", "server")

from .limits import DEFAULT, Limits  # noqa: E402
from .style import PAGE_CSS  # noqa: E402

HOUSEKEEPING_MS = 10_000  # drop idle cached fields and frames, give memory back
#: the explorer's own scripts (app/static), served at /STATIC_ROUTE/; PAGE_JS: those every page
#: loads, after BokehJS and before its document is rendered (Panel's ``js_files``)
STATIC_DIR, STATIC_ROUTE = Path(__file__).resolve().parent / "static", "md-static"
PAGE_JS = {"microdisk_visual_css": f"{STATIC_ROUTE}/visual_css.js"}   # see the file
ENV_PROCS = "MICRODISK_PROCS"
PAGES_BUILT = [0]          # pages this process has built (its start-up warm-up waits for one)
PR_SET_PDEATHSIG = 1       # prctl(2): the signal a process gets when its parent dies


def default_procs() -> int:
    """Server processes: $MICRODISK_PROCS, else one per core up to 2.  Building a page is pure
    Python on the event loop (~0.3 s of one core per new session): a second process halves the
    time a classroom waits; more rarely pay for their memory (~130 MB each)."""
    from solver.cluster import default_workers

    value = os.environ.get(ENV_PROCS, "")
    return int(value) if value.strip() else min(2, default_workers())


def follow_parent(parent: int) -> None:
    """In a server process forked by Bokeh: end when the parent ends (Linux ``PR_SET_PDEATHSIG``;
    the parent, tornado's supervisor, neither forwards signals nor outlives its children)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: the children stay until stopped themselves
        pass
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the parent's handler is not for children
    if os.getppid() != parent:  # the parent ended before prctl took effect
        os._exit(0)


def share_connections() -> None:
    """Accept one connection per wake-up.  All server processes wait on the one listening socket;
    tornado accepts up to 128 pending connections at each wake-up, so the process that woke first
    took a whole classroom's burst while the other stayed idle.  One at a time, a process busy
    building a page leaves the next connection to an idle one."""
    from tornado import netutil

    netutil._DEFAULT_BACKLOG = 1  # noqa: SLF001 - read by add_accept_handler at each wake-up


def exit_on_sigterm() -> None:
    """SIGTERM (``docker stop``, a test's ``terminate``) ends the supervising parent as an exit
    does: its embedded cluster is closed by the exit handlers, the children follow it.  Further
    SIGTERMs are ignored while it exits (SIGKILL still ends it)."""
    import signal

    def handler(signum, frame):
        # once: a second SIGTERM (GNU timeout signals the process and then its process group)
        # must not interrupt the exit handlers that are closing the cluster
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, handler)


def create_app(engine, limits: Limits, gl_message: str | None = None) -> None:
    """Build the page of one browser session on the current document (Panel calls this per session).

    All roots are added under one frozen document, so Bokeh collects the page's models once instead
    of once per root (about 3x faster: this runs on the server's event loop for every session).
    Bokeh's property validation is off while the page is built (a fifth of the build time): the
    values come from the explorer's own code (URL values are checked by :func:`app.state.from_query`
    before they reach a model), and the page is compared with one built with validation on in the tests
    (tests/test_app_session.py::test_page_is_the_same_without_property_validation; Bokeh converts
    a value only when its validation fails, so figure titles are given as ``Title`` models)."""
    import panel as pn
    from bokeh.core.property.validation import validate

    from .state import query_values

    with validate(False):
        build_page(query_values(pn.state.session_args), engine, limits, gl_message)
    PAGES_BUILT[0] += 1


#: system fonts only (no web font request): Open Sans where installed, then the platform's own
LOCAL_FONTS = "'Open Sans', system-ui, 'Segoe UI', Roboto, 'Helvetica Neue', Arial, 'DejaVu Sans', sans-serif"


_DESIGN: list = []


def offline_design():
    """Panel's Fast design without its Google Fonts stylesheet (Panel has no option for it), so the
    page never waits for a font server it cannot reach.  Named and placed like Fast, so its own
    relative resources (fast_design.js) resolve as before."""
    if not _DESIGN:
        from panel.theme import Fast

        _DESIGN.append(type("Fast", (Fast,), {"_resources": {**Fast._resources, "font": {}},
                                              "__module__": Fast.__module__}))
    return _DESIGN[0]


def serve_styles_locally(doc) -> None:
    """Components' stylesheets from this server, not from Panel's CDN.  Panel points a model's
    stylesheets at its CDN until the page's HTML is rendered, and patches only the models of the
    document's roots then: a model made in between (a session's first results) kept the CDN URL,
    which fails offline.  Setting the page's local ``dist_url`` first makes every model local."""
    from panel.io.resources import LOCAL_DIST
    from panel.io.state import state

    if doc is not None:
        local = f"{state.rel_path}/{LOCAL_DIST}" if state.rel_path else LOCAL_DIST
        doc._template_variables["dist_url"] = local


#: a URL switch: toggles query key %KEY% (value %ON% when on) in the address and reloads the page
#: (window.URL: in an inline handler, plain URL is document.URL, a string)
_SWITCH_JS = ("const u = new window.URL(window.location.href); const p = u.searchParams;"
              "if (p.get('%KEY%') === '%ON%') p.delete('%KEY%'); else p.set('%KEY%', '%ON%');"
              "window.location.assign(u.toString());")
_SWITCH_STYLE = ("margin: 0 4px; padding: 6px 14px; border-radius: 4px; border: 1px solid #ffffff99; "
                 "cursor: pointer; font: inherit; color: #fff; background: ")


def page_switches(state) -> list:
    """The header's 'presentation' and 'dark' switches: each reloads the page with its URL key
    toggled, the rest of the URL kept (the layout and the theme are chosen when a page is built).
    Plain buttons in one HTML pane: no Bokeh model or server round trip per switch."""
    import html

    import panel as pn

    buttons = []
    for key, on, label, active in (("present", "1", "presentation", state.present),
                                   ("theme", "dark", "dark", state.theme == "dark")):
        js = html.escape(_SWITCH_JS.replace("%KEY%", key).replace("%ON%", on))
        fill = "#ffffff44" if active else "transparent"
        buttons.append(f'<button class="md-switch-{key}" aria-pressed="{str(active).lower()}" '
                       f'style="{_SWITCH_STYLE}{fill}" onclick="{js}">{label}</button>')
    return [pn.pane.HTML("".join(buttons), margin=(12, 4), css_classes=["md-switches"],
                         styles={"white-space": "nowrap"})]


def page_key(request) -> tuple[str, str, bool]:
    """Which cached page answers a plain GET: one per layout and theme (the template is rendered
    from it), whatever else the URL holds; unknown values share the default's."""
    from .state import TRUE

    def arg(name: str) -> str:
        return request.arguments.get(name, [b""])[0].decode("utf-8", "replace")

    return request.path, "dark" if arg("theme") == "dark" else "default", arg("present") in TRUE


def presentation_theme(base):
    """``base`` (the design's Bokeh theme, or None) with fonts for the back of a lecture hall."""
    from bokeh.themes import Theme

    attrs = dict(base._json.get("attrs", {})) if base is not None and hasattr(base, "_json") else {}
    bigger = {"Axis": {"axis_label_text_font_size": "17px", "major_label_text_font_size": "15px"},
              "Title": {"text_font_size": "17px"}, "Legend": {"label_text_font_size": "14px"},
              "ColorBar": {"major_label_text_font_size": "14px", "title_text_font_size": "15px"}}
    for model, props in bigger.items():
        attrs[model] = {**attrs.get(model, {}), **props}
    return Theme(json={"attrs": attrs})


def build_page(args: dict[str, str], engine, limits: Limits, gl_message: str | None) -> None:
    """The explorer's page (:class:`app.session.Explorer` in Panel's template) on the current document."""
    import panel as pn

    from .session import Explorer

    serve_styles_locally(pn.state.curdoc)
    ex = Explorer(args, gl_message, engine=engine, limits=limits)
    template = pn.template.FastListTemplate(
        design=offline_design(),
        font=LOCAL_FONTS,
        font_url="",          # no web font: the page works offline (a lecture hall without a network)
        title="microdisk explorer: micro-ring in viscous fluid",
        sidebar=ex.sidebar,
        main=ex.main,
        sidebar_width=330,
        accent="#1f77b4",
        header=page_switches(ex.state),
        collapsed_sidebar=ex.state.present,
        theme="dark" if ex.state.theme == "dark" else "default",
        theme_toggle=False,   # ours keeps the rest of the URL (page_switches)
        meta_viewport="width=device-width, initial-scale=1",   # a phone gets its own width
        # Panel's busy indicator follows the process-wide ``state.busy``: every widget event of any
        # session re-rendered the spinner of every open session (O(sessions^2) patches; 25 % of the
        # server's time with 30 sessions).  The status area shows this session's own work instead.
        busy_indicator=None,
    )
    doc = pn.state.curdoc
    with doc.models.freeze():
        template.server_doc(doc=doc, title="microdisk explorer", location=True)
    if ex.state.present:
        doc.theme = presentation_theme(doc.theme)


def health_handler(engine):
    """``GET /health``: 200 and JSON while the compute engine has workers, else 503 (for a
    container's HEALTHCHECK or a load balancer; no session is created)."""
    import json

    from tornado.web import RequestHandler

    class Health(RequestHandler):
        async def get(self) -> None:
            from .session import LIVE

            info = {**await engine.health(), "sessions": len(LIVE), "pid": os.getpid()}
            self.set_status(200 if info["ok"] else 503)
            self.set_header("Content-Type", "application/json")
            self.write(json.dumps(info))

    return Health


def quiet_closed_websockets() -> None:
    """A tab closed while a message to it was being written leaves tornado's write task with a
    ``WebSocketClosedError`` nobody retrieves; asyncio would log it as a traceback.  It is routine
    (the session is discarded anyway): log one debug line instead, leave every other error alone."""
    import asyncio

    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    loop = asyncio.get_running_loop()
    default = loop.get_exception_handler()

    def handler(loop, context) -> None:
        if isinstance(context.get("exception"), WebSocketClosedError | StreamClosedError):
            logging.getLogger("app").debug("write to a closed websocket dropped")
            return
        if default is not None:
            default(loop, context)
        else:
            loop.default_exception_handler(context)

    loop.set_exception_handler(handler)


def skip_mathjax() -> None:
    """Panel sends BokehJS's MathJax bundle (1.8 MB, the largest script of the page) to every page
    that has an HTML pane, in case it holds LaTeX; the explorer's never do.  Bokeh's own test (a
    model with TeX text) still applies."""
    from panel.io import resources

    if hasattr(resources, "_panel_use_mathjax"):
        resources._panel_use_mathjax = lambda roots: False


def skip_webgl() -> None:
    """A Bokeh server sends BokehJS's WebGL bundle (0.19 MB) to every page, since it cannot know in
    advance what a session will draw; no plot of the explorer asks for WebGL."""
    from bokeh.resources import Resources

    Resources._default_components = [c for c in Resources._default_components if c != "bokeh-gl"]


def tune_gc() -> None:
    """After start-up: move the objects alive now (modules, classes, the cached page) out of the
    collector's reach and collect less often.  Building a page allocates ~10^5 objects, and with
    CPython's default thresholds the collector then took about a third of the build time."""
    import gc

    gc.collect()
    gc.freeze()
    gc.set_threshold(20_000, 20, 20)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="microdisk-explorer", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--port", type=int, default=5006)
    ap.add_argument("--address", default="127.0.0.1")
    ap.add_argument(
        "--allow-websocket-origin",
        action="append",
        default=None,
        help="host[:port] allowed to open the websocket (repeatable; default: "
        "$MICRODISK_ALLOW_WEBSOCKET_ORIGIN, comma-separated, else the bound address)",
    )
    ap.add_argument("--show", action="store_true", help="open a browser")
    ap.add_argument("--no-3d", action="store_true", help="skip the GL probe and disable the 3-D view")
    ap.add_argument("--no-spare-page", action="store_true",
                    help="build every page when its browser connects (default: each server process keeps "
                    "one default page built in advance, app.spare)")
    ap.add_argument("--scheduler", default=None,
                    help="address of an existing Dask scheduler (default: $MICRODISK_SCHEDULER, else an "
                    "embedded LocalCluster)")
    ap.add_argument("--workers", type=int, default=None,
                    help="worker processes of the embedded cluster (default: one per core)")
    ap.add_argument("--procs", type=int, default=None,
                    help=f"server processes sharing the port, all on the same compute engine (default: "
                    f"${ENV_PROCS}, else one per core up to 2)")
    limits = ap.add_argument_group("limits of one request (values beyond them are clamped)")
    for f in fields(Limits):
        limits.add_argument(Limits.flag(f.name), dest=f.name, type=type(getattr(DEFAULT, f.name)),
                            default=getattr(DEFAULT, f.name), help=f"default {getattr(DEFAULT, f.name)}")
    return ap


def main(argv: list[str] | None = None) -> None:
    a = parser().parse_args(argv)
    try:
        limits = Limits(**{f.name: getattr(a, f.name) for f in fields(Limits)})
        procs = a.procs if a.procs is not None else default_procs()
        if procs < 1:
            raise ValueError(f"--procs must be at least 1 (got {procs})")
    except ValueError as exc:
        print(f"microdisk-explorer: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    import panel as pn

    from .engine import Engine
    from .gl import probe
    from .spare import install as install_spare
    from .warmup import warm_cache, warm_page

    gl_message = "disabled by --no-3d" if a.no_3d else probe()
    engine = Engine(a.scheduler, a.workers, limits)
    engine.start()
    env_origins = [
        o.strip() for o in os.environ.get("MICRODISK_ALLOW_WEBSOCKET_ORIGIN", "").split(",") if o.strip()
    ]
    origins = a.allow_websocket_origin or env_origins or [
        f"{a.address}:{a.port}", f"localhost:{a.port}", f"127.0.0.1:{a.port}"]
    # A plain GET (crawler, link preview, reload) gets the page rendered from one cached session;
    # a session of its own is created only when its browser opens the websocket.
    pn.config.reuse_sessions = True
    pn.config.session_key_func = page_key
    skip_mathjax()
    skip_webgl()
    pn.extension()
    pn.config.raw_css = [*pn.config.raw_css, PAGE_CSS]   # the page around the widgets (app.style)
    pn.config.js_files = {**pn.config.js_files, **PAGE_JS}
    parent = os.getpid()
    print(
        f"microdisk explorer at http://{a.address}:{a.port}/  (compute: {engine.describe()}; "
        f"{procs} server process{'es' if procs > 1 else ''}"
        + (f"; 3-D: {gl_message}" if gl_message else "") + ")",
        flush=True,
    )
    # with procs > 1 this forks: the parent stays inside as the children's supervisor (and keeps
    # the embedded cluster), each child returns here with a server of its own on the shared port
    if procs > 1:
        from .recycle import allow_restarts

        exit_on_sigterm()
        allow_restarts()
    from tornado.web import StaticFileHandler

    try:
        server = pn.serve(
            {"/": lambda: create_app(engine, limits, gl_message)},
            port=a.port,
            address=a.address,
            show=a.show and procs == 1,
            websocket_origin=origins,
            title="microdisk explorer",
            threaded=False,
            start=False,
            extra_patterns=[(r"/health", health_handler(engine)),
                            (rf"/{STATIC_ROUTE}/(.*)", StaticFileHandler, {"path": str(STATIC_DIR)})],
            num_procs=procs,
            # a closed tab's session (and its memory) goes 15-20 s after the close instead of
            # 15-32 s; the lifetime stays Bokeh's 15 s, which covers BokehJS's reconnection
            # attempts at 0, 2, 6 and 14 s after a dropped connection
            check_unused_sessions=5000,
        )
    except KeyboardInterrupt:  # the supervising parent, stopped by Ctrl-C with its children
        return
    recycler = None
    if procs > 1:
        from tornado.process import task_id

        from .recycle import Recycler

        follow_parent(parent)
        share_connections()
        engine.forked()
        recycler = Recycler(server, task_id())
        if a.show and task_id() == 0:
            server.io_loop.add_callback(server.show, "/")

    spare = install_spare(server, spares=not a.no_spare_page)

    async def startup() -> None:
        quiet_closed_websockets()
        await engine.connect()
        await warm_cache(engine)
        local = "127.0.0.1" if a.address in ("", "0.0.0.0", "::") else a.address
        await warm_page(f"http://{local}:{a.port}/", built=lambda: PAGES_BUILT[0] > 0)
        if spare is not None:   # before the memory at rest is taken: it includes the spare
            await spare.try_build()
        tune_gc()
        if recycler is not None:
            recycler.at_rest()

    def housekeeping() -> None:
        engine.housekeeping()
        if recycler is not None:
            recycler.check()

    server.io_loop.add_callback(startup)
    from tornado.ioloop import PeriodicCallback

    PeriodicCallback(housekeeping, HOUSEKEEPING_MS).start()
    server.start()
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        if procs > 1:
            # a forked child: the cluster, its worker processes and the interpreter's exit handlers
            # belong to the parent (run here, multiprocessing's would terminate the parent's workers)
            logging.shutdown()
            os._exit(0)


if __name__ == "__main__":
    main()
