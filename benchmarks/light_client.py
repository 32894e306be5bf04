"""A browser-like explorer session without a browser: Bokeh's Python client over the websocket.

    python benchmarks/light_client.py URL [--arg eta2=0.0021] [--steps 3] [--clients 1]
    python benchmarks/light_client.py --prove-onload     # the DocumentReady mechanism, on a tiny app

One :class:`LightClient` (a thread with its own Tornado IOLoop) does what a browser tab does, minus
rendering.  It stands for a student's browser on another machine: it reads the messages as JSON and
builds no Bokeh models (building the explorer's ~280 models took a third of a second of CPU per
client, which on this 2-core machine was taken from the server being measured).  The server sees
the same messages as from BokehJS:

1. opens a session for the page URL with query arguments (Bokeh's ``ClientSession``: the websocket
   URL carries them, so the server's ``pn.state.session_args`` sees them as for a page load);
2. pulls the document (PULL-DOC-REQ / PULL-DOC-REPLY) and finds two models in its JSON: the readout
   (the Panel HTML model whose ``css_classes`` contain ``md-readout``; its escaped text holds
   ``<b class='md-abs-nd'>VALUE</b>``) and the gap slider (the ``Slider`` whose title contains 'gap');
3. sends Bokeh's ``DocumentReady`` event, as BokehJS does once every root view has rendered: one
   PATCH-DOC message ``{"events": [{"kind": "MessageSent", "msg_type": "bokeh_event", "msg_data":
   {"type": "event", "name": "document_ready", "values": {"type": "map"}}}]}`` (what
   ``doc.callbacks.send_event(DocumentReady())`` serializes to).  The server's document runs its
   ``document_ready`` callbacks, among them Panel's ``state._schedule_on_load``: the
   ``pn.state.onload`` callbacks fire.  ``--prove-onload`` shows it on a tiny Panel app whose readout
   is only filled in by ``pn.state.onload``;
4. reads every PATCH-DOC message of the server (a reader task) and follows the ``ModelChanged``
   events of the readout's text and the slider's value: the time of the first value is the time to
   readout;
5. moves the gap slider like a browser key press: ``value`` (one PATCH-DOC), then
   ``value_throttled`` (a second one), and times step -> readout shows a different value.

All times are taken in this process (``time.perf_counter``), when the message that changes the readout
has been read.  Every wait has a deadline: a client that sees no readout is reported as failed
with the reason, it never hangs; a watchdog closes the websocket at the hard deadline."""

from __future__ import annotations

import argparse
import asyncio
import html
import re
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any

_VALUE = re.compile(r"""<b class=['"]md-abs-nd['"]>([^<]+)</b>""")


def _allow_slow_handshake(seconds: float) -> None:
    """Tornado gives a websocket handshake 20 s (its HTTPRequest defaults, which Bokeh's client does
    not override); a busy server that creates many sessions takes longer to answer, and a browser
    would wait.  The client's own deadline and watchdog bound the wait instead."""
    from tornado.httpclient import HTTPRequest

    d = HTTPRequest._DEFAULTS
    for key in ("connect_timeout", "request_timeout"):
        d[key] = max(d.get(key) or 0.0, seconds)


class ClientFailure(Exception):
    pass


@dataclass
class LightResult:
    label: str
    args: dict[str, str]
    ok: bool = False
    error: str | None = None
    t_start: float = 0.0  # perf_counter when the client started
    t_connected: float | None = None  # websocket open and acknowledged
    t_pulled: float | None = None  # document received and built
    t_ready: float | None = None  # readout first shows a value
    first_value: str | None = None
    steps_s: list[float] = field(default_factory=list)  # step -> new readout value
    step_values: list[str] = field(default_factory=list)
    messages: int = 0  # messages received after the pull
    server_errors: list[str] = field(default_factory=list)

    def since(self, t0: float, t: float | None) -> float | None:
        return None if t is None else t - t0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ready_s"] = self.since(self.t_start, self.t_ready)
        d["pull_s"] = self.since(self.t_start, self.t_pulled)
        return d


def readout_value(readout: dict | None) -> str | None:
    """The |ω| a1²/ν shown by the readout (its model's id and text), or None while there is none."""
    if readout is None:
        return None
    m = _VALUE.search(html.unescape(readout["text"] or ""))
    return m.group(1).strip() if m else None


class LightClient(threading.Thread):
    """One session: pull, DocumentReady, wait for the readout, ``steps`` gap-slider steps.

    ``start_at``: perf_counter time the timings count from (default: when the thread starts);
    ``release``: after its steps the client keeps its connection open (still applying the server's
    messages) until this event is set or the hard deadline passes, so that all sessions of a run stay
    connected until every one is done."""

    def __init__(
        self,
        url: str,
        args: dict[str, str] | None = None,
        *,
        label: str = "",
        steps: int = 3,
        step_um: float = 0.1,
        alternate: bool = False,
        pause: float = 0.5,
        timeout: float = 120.0,
        step_timeout: float = 60.0,
        send_ready: bool = True,
        release: threading.Event | None = None,
        hold_max: float = 600.0,
        start_at: float | None = None,
    ) -> None:
        super().__init__(daemon=True, name=f"light-{label}")
        self.url = url
        self.args = dict(args or {})
        self.steps = steps
        self.step_um = step_um
        self.alternate = alternate
        self.pause = pause
        self.timeout = timeout
        self.step_timeout = step_timeout
        self.send_ready = send_ready
        self.release = release
        self.hold_max = hold_max
        self.start_at = start_at
        self.result = LightResult(label=label, args=self.args)
        self.session = None
        self.readout = None
        self.slider = None
        self._closed = False
        self._watchdog: threading.Timer | None = None
        self.steps_done = threading.Event()  # set when the steps are over (or the client failed)
        _allow_slow_handshake(timeout)  # here, in the thread that creates the clients

    # ---- thread --------------------------------------------------------------------------------
    def run(self) -> None:
        r = self.result
        r.t_start = self.start_at if self.start_at is not None else time.perf_counter()
        hard = self.timeout + self.steps * (self.pause + self.step_timeout) + self.hold_max + 30
        self._watchdog = threading.Timer(max(1.0, r.t_start + hard - time.perf_counter()), self._kill)
        self._watchdog.daemon = True
        self._watchdog.start()
        try:
            self._pull()
            loop = self.session._connection.io_loop
            loop.run_sync(self._drive)
            r.ok = True
        except Exception as exc:  # noqa: BLE001 - reported per session
            r.error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")
        finally:
            self.steps_done.set()
            self._watchdog.cancel()
            self._close()

    def _kill(self) -> None:  # watchdog thread: close the socket, every wait then ends
        s = self.session
        if s is not None:
            try:
                s._connection.io_loop.add_callback(s._connection.close, "watchdog")
            except Exception:  # noqa: BLE001 - loop already closed
                pass

    def _close(self) -> None:
        s = self.session
        if s is None:
            return
        loop = s._connection.io_loop
        try:
            s.close("benchmark done")
            loop.run_sync(lambda: asyncio.sleep(0.05))  # let the close frame go out
        except Exception:  # noqa: BLE001
            pass
        try:
            loop.close(all_fds=True)
        except Exception:  # noqa: BLE001
            pass

    # ---- protocol ------------------------------------------------------------------------------
    def _pull(self) -> None:
        """Connect and pull the document; find the readout and the gap slider in its JSON."""
        from bokeh.client.session import ClientSession
        from bokeh.client.util import websocket_url_for_server_url

        r = self.result
        self.session = s = ClientSession(
            websocket_url=websocket_url_for_server_url(self.url), arguments=self.args or None
        )
        s.connect()
        s.check_connection_errors()
        r.t_connected = time.perf_counter()
        conn = s._connection
        reply = conn._send_message_wait_for_reply(conn._protocol.create("PULL-DOC-REQ"))
        if reply is None:
            raise ClientFailure("connection lost before the document arrived")
        if reply.header["msgtype"] == "ERROR":
            raise ClientFailure(f"pull failed: {reply.content.get('text')}")
        for obj in _objects(reply.content["doc"]["roots"]):
            attrs = obj.get("attributes", {})
            if self.readout is None and "md-readout" in (attrs.get("css_classes") or []):
                self.readout = {"id": obj["id"], "text": attrs.get("text", "")}
            title = str(attrs.get("title", "")).lower()
            if self.slider is None and obj.get("name") == "Slider" and "gap" in title:
                self.slider = {"id": obj["id"], **{k: attrs.get(k) for k in ("value", "start", "end")}}
        r.t_pulled = time.perf_counter()
        if self.readout is None:
            raise ClientFailure("no md-readout model in the document")
        v = readout_value(self.readout)
        if v is not None:
            r.t_ready, r.first_value = r.t_pulled, v

    async def _send(self, *events: dict) -> None:
        """One PATCH-DOC message with these events, as BokehJS sends a change of the page."""
        from bokeh.protocol.messages.patch_doc import patch_doc

        msg = patch_doc(patch_doc.create_header(), {}, {"events": list(events)})
        await self.session._connection.send_message(msg)

    async def send_document_ready(self) -> None:
        """What BokehJS sends once the page has rendered: a PATCH-DOC with one MessageSent event
        (msg_type 'bokeh_event', msg_data the serialized DocumentReady)."""
        await self._send({"kind": "MessageSent", "msg_type": "bokeh_event",
                          "msg_data": {"type": "event", "name": "document_ready", "values": {"type": "map"}}})

    def _apply(self, events: list[dict]) -> None:
        """The changes of the readout's text and of the slider's value (every other event is only
        received, as a browser receives what it does not display)."""
        for ev in events:
            if ev.get("kind") != "ModelChanged":
                continue
            target = ev.get("model", {}).get("id")
            if self.readout is not None and target == self.readout["id"] and ev.get("attr") == "text":
                self.readout["text"] = ev.get("new") or ""
            elif self.slider is not None and target == self.slider["id"] and ev.get("attr") == "value":
                self.slider["value"] = ev.get("new")

    async def _reader(self, changed: asyncio.Event) -> None:
        conn = self.session._connection
        while True:
            msg = await conn._pop_message()
            if msg is None:
                self._closed = True
                changed.set()
                return
            self.result.messages += 1
            if msg.msgtype == "PATCH-DOC":
                try:
                    self._apply(msg.content.get("events", []))
                except Exception as exc:  # noqa: BLE001 - recorded, the session goes on
                    self.result.server_errors.append(f"patch not read: {exc!r}"[:200])
            elif msg.msgtype == "ERROR":
                self.result.server_errors.append(str(msg.content.get("text", ""))[:200])
            changed.set()

    async def _until(self, changed: asyncio.Event, pred, deadline: float, what: str, limit: float):
        while True:
            v = pred()
            if v:
                return v
            if self._closed:
                raise ClientFailure(f"connection closed while waiting for {what}")
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                raise ClientFailure(f"no {what} within {limit:g} s")
            changed.clear()
            try:
                await asyncio.wait_for(changed.wait(), remaining)
            except TimeoutError:
                pass

    async def _drive(self) -> None:
        r = self.result
        changed = asyncio.Event()
        reader = asyncio.ensure_future(self._reader(changed))
        try:
            if self.send_ready:
                await self.send_document_ready()
            if r.t_ready is None:
                r.first_value = await self._until(
                    changed, lambda: readout_value(self.readout), r.t_start + self.timeout, "readout",
                    self.timeout,
                )
                r.t_ready = time.perf_counter()
            if self.steps and self.slider is None:
                raise ClientFailure("no gap slider in the document")
            for k in range(self.steps):
                await asyncio.sleep(self.pause)
                before = readout_value(self.readout)
                sign = -1 if (self.alternate and k % 2) else 1
                s = self.slider
                new = min(s["end"], max(s["start"], round(s["value"] + sign * self.step_um, 9)))
                s["value"] = new
                t0 = time.perf_counter()
                change = {"kind": "ModelChanged", "model": {"id": s["id"]}, "new": new}
                await self._send({**change, "attr": "value"})            # as during a drag / key press
                await self._send({**change, "attr": "value_throttled"})  # the release
                v = await self._until(
                    changed,
                    lambda b=before: (v := readout_value(self.readout)) is not None and v != b and v,
                    t0 + self.step_timeout,
                    f"new readout after step {k + 1}",
                    self.step_timeout,
                )
                r.steps_s.append(time.perf_counter() - t0)
                r.step_values.append(v)
            self.steps_done.set()
            hold_until = time.perf_counter() + self.hold_max
            while self.release is not None and not self.release.is_set() and not self._closed:
                if time.perf_counter() > hold_until:
                    break
                await asyncio.sleep(0.1)
        finally:
            reader.cancel()


def _objects(value: Any):
    """Every serialized Bokeh model (``{"type": "object", "id": ...}``) inside a document's JSON."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            if v.get("type") == "object" and "id" in v:
                yield v
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)


def run_clients(clients: list[LightClient], budget: float, release: threading.Event | None = None,
                on_all_done=None) -> list[LightResult]:
    """Start every client; when all have done their steps (at most ``budget`` s), call
    ``on_all_done()``, set ``release`` (the clients' hold) and join them."""
    for c in clients:
        c.start()
    deadline = time.perf_counter() + budget
    for c in clients:
        c.steps_done.wait(max(0.0, deadline - time.perf_counter()))
    if on_all_done is not None:
        on_all_done()
    if release is not None:
        release.set()
    for c in clients:
        c.join(max(5.0, deadline - time.perf_counter()))
    return [c.result for c in clients]


# ---- the DocumentReady proof on a tiny Panel app ---------------------------------------------------
TINY_APP = r"""
import sys
import panel as pn

def app():
    readout = pn.pane.HTML("<span>waiting for onload</span>", css_classes=["md-readout"])
    gap = pn.widgets.FloatSlider(name="gap a3 - a2", start=0.1, end=100.0, step=0.1, value=9.5)
    def show(v):
        readout.object = f"<b class='md-abs-nd'>{2 * v:.6g}</b>"
    def loaded():
        print("ONLOAD", dict(pn.state.session_args), flush=True)
        show(gap.value)
    gap.param.watch(lambda e: show(e.new), "value_throttled")
    pn.state.onload(loaded)
    print("SESSION", dict(pn.state.session_args), flush=True)
    return pn.Column(readout, gap)

port = int(sys.argv[1])
pn.serve({"/": app}, port=port, address="127.0.0.1", show=False, threaded=False,
         websocket_origin=[f"127.0.0.1:{port}"])
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def prove_onload() -> int:
    """Serve TINY_APP (its readout is filled in only by pn.state.onload) and connect twice: without
    DocumentReady (expected: no readout, no ONLOAD line) and with it (readout, steps, ONLOAD)."""
    import urllib.request

    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-c", TINY_APP, str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    drain = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    drain.start()
    url = f"http://127.0.0.1:{port}/"
    try:
        deadline = time.time() + 60
        while True:
            try:
                urllib.request.urlopen(url, timeout=5).close()
                break
            except OSError:
                if time.time() > deadline or proc.poll() is not None:
                    print("tiny app did not start:", "".join(lines))
                    return 1
                time.sleep(0.3)
        time.sleep(0.5)
        outcome = {}
        for send in (False, True):
            n0 = sum(ln.startswith("ONLOAD") for ln in lines)
            c = LightClient(url, {"probe": "ready" if send else "silent"}, label=str(send), steps=2,
                            pause=0.2, timeout=5.0, step_timeout=5.0, send_ready=send, hold_max=0)
            c.start()
            c.join(30)
            time.sleep(0.5)
            onloads = sum(ln.startswith("ONLOAD") for ln in lines) - n0
            r = c.result
            outcome[send] = (r.ok, onloads)
            print(f"DocumentReady sent: {send!s:5}  onload callbacks run: {onloads}  readout: "
                  f"{r.first_value or '-'}"
                  + (f" after {1e3 * (r.t_ready - r.t_start):.0f} ms" if r.t_ready else "")
                  + f"  steps: {r.step_values} in {[round(1e3 * s) for s in r.steps_s]} ms"
                  + (f"  ({r.error})" if r.error else ""))
        print("server said:", " | ".join(ln.strip() for ln in lines if ln.startswith(("SESSION", "ONLOAD"))))
        proven = outcome[True] == (True, 1) and outcome[False] == (False, 0)
        print("DocumentReady -> pn.state.onload:", "proven" if proven else "NOT proven")
        return 0 if proven else 1
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("url", nargs="?", default="http://127.0.0.1:5006/")
    ap.add_argument("--arg", action="append", default=[], metavar="KEY=VALUE", help="query argument")
    ap.add_argument("--clients", type=int, default=1)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--no-ready", action="store_true", help="do not send DocumentReady")
    ap.add_argument("--prove-onload", action="store_true", help="run the DocumentReady proof and exit")
    a = ap.parse_args()
    if a.prove_onload:
        sys.exit(prove_onload())
    args = dict(kv.split("=", 1) for kv in a.arg)
    t0 = time.perf_counter()
    clients = [
        LightClient(a.url, args, label=str(i), steps=a.steps, timeout=a.timeout, send_ready=not a.no_ready,
                    start_at=t0, hold_max=0)
        for i in range(a.clients)
    ]
    for r in run_clients(clients, a.timeout + a.steps * 61 + 60):
        ready = f"{r.t_ready - t0:.2f} s" if r.t_ready else "-"
        print(f"client {r.label}: ready {ready} value {r.first_value}, steps "
              f"{[round(1e3 * s) for s in r.steps_s]} ms -> {r.step_values}, {r.messages} messages"
              + (f", FAILED: {r.error}" if not r.ok else ""))


if __name__ == "__main__":
    main()
