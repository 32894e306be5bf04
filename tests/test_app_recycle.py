"""The recycling of idle server processes whose memory has grown (app/recycle.py), with a stand-in
server: never while a browser is connected, one process after the other, and the stop of accepting
before the exit."""

from __future__ import annotations

import pytest

pytest.importorskip("psutil")

from app import recycle  # noqa: E402


class Session:
    def __init__(self, connections: int) -> None:
        self.connection_count = connections


class FakeServer:
    def __init__(self) -> None:
        self.sessions: list[Session] = []
        self.stopped = False
        self.later: list = []
        self._http = self
        self.io_loop = self

    def get_sessions(self):
        return self.sessions

    def stop(self) -> None:  # HTTPServer.stop
        self.stopped = True

    def call_later(self, delay, fn) -> None:
        self.later.append(fn)


@pytest.fixture
def world(monkeypatch):
    state = {"rss": 100.0, "now": 0.0, "exited": None}
    monkeypatch.setattr(recycle, "rss_mb", lambda: state["rss"])
    monkeypatch.setattr(recycle.time, "monotonic", lambda: state["now"])
    monkeypatch.setattr(recycle.os, "_exit", lambda status: state.update(exited=status))
    return state


def test_an_idle_grown_process_stops_accepting_then_exits_for_a_restart(world):
    server = FakeServer()
    r = recycle.Recycler(server, task=0, growth_mb=24, fraction=0.1, idle_s=10)
    r.check()  # not at rest yet: nothing
    r.at_rest()
    assert r.limit() == 124
    server.sessions = [Session(1)]
    world["rss"] = 190.0
    for world["now"] in (0, 20, 40):  # a browser is connected: never
        r.check()
    assert not server.stopped
    server.sessions = [Session(0)]  # the tab closed; its session is not discarded yet
    world["now"] = 50
    r.check()
    world["now"] = 59
    r.check()
    assert not server.stopped  # idle for 9 s only
    world["now"] = 61
    r.check()
    assert server.stopped and world["exited"] is None
    server.sessions = [Session(1)]  # accepted just before the stop: served until it closes
    server.later.pop()()
    assert world["exited"] is None
    server.sessions = []
    server.later.pop()()
    assert world["exited"] == recycle.EXIT_STATUS


def test_no_recycle_below_the_limit_and_the_second_process_waits_longer(world):
    server = FakeServer()
    first = recycle.Recycler(server, task=0, idle_s=10)
    second = recycle.Recycler(FakeServer(), task=1, idle_s=10)
    for r in (first, second):
        r.at_rest()
    world["rss"] = 100 + recycle.GROWTH_MB - 1  # grown, but less than the limit
    for world["now"] in (0, 100, 200):
        first.check()
    assert not server.stopped
    world["rss"] = 200.0
    for world["now"] in (300, 311):
        first.check()
        second.check()
    assert first.stopping and not second.stopping
    world["now"] = 321
    second.check()
    assert second.stopping


def test_the_supervisor_restarts_without_end(monkeypatch):
    from tornado import process

    seen = {}
    monkeypatch.setattr(process, "fork_processes", lambda n, max_restarts=None: seen.update(m=max_restarts))
    recycle.allow_restarts()
    process.fork_processes(2)
    assert seen["m"] > 10**6


def test_server_processes_share_the_port_and_end_with_their_parent():
    """``--procs 2``: two page-serving processes forked by the supervisor, both answering on the
    one port, using the one embedded cluster; stopping the supervisor (SIGTERM) ends every
    descendant, Dask's workers included."""
    pytest.importorskip("distributed")
    import json
    import time
    import urllib.error
    import urllib.request

    import psutil
    from test_app import free_port, start_server, stop_server

    port = free_port()
    proc = start_server(port, "--procs", "2", "--no-3d")
    try:
        sup = psutil.Process(proc.pid)
        deadline = time.time() + 30
        while time.time() < deadline:
            servers = [c for c in sup.children() if c.cmdline()[1:3] == ["-m", "app"]]
            if len(servers) == 2:
                break
            time.sleep(0.3)
        assert len(servers) == 2
        health = {}
        while time.time() < deadline:  # a process answers 503 until its Dask client has connected
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=10) as r:
                    health = json.load(r)
                break
            except urllib.error.HTTPError:
                time.sleep(0.3)
        assert health["ok"] and health["workers"] >= 1 and health["pid"] in {s.pid for s in servers}
        assert "embedded LocalCluster" in health["engine"]
        family = sup.children(recursive=True)
    finally:
        stop_server(proc)
    gone, alive = psutil.wait_procs(family, timeout=20)
    assert not alive, [p.cmdline() for p in alive]


def test_procs_must_be_positive(capsys):
    from app.__main__ import main

    with pytest.raises(SystemExit) as exc:
        main(["--procs", "0"])
    assert exc.value.code == 2 and "--procs must be at least 1" in capsys.readouterr().err
