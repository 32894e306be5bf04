"""Batch tools on the compute engine (Dask distributed) and the solver's time budget."""

from __future__ import annotations

import time

import pytest

from solver import stress
from solver.budget import ComputationTimeout, time_limit
from solver.modes import find_modes
from solver.params import preset


def test_time_limit_stops_a_long_search():
    started = time.monotonic()
    with pytest.raises(ComputationTimeout, match="time limit of 0.2 s"):
        with time_limit(0.2):
            find_modes(preset("paper"), "both", "elastic", 7, 50, high_precision=False)  # ~8 s
    assert time.monotonic() - started < 2.0
    with time_limit(60):  # a generous limit changes nothing
        assert find_modes(preset("paper"), "both", "rigid", 2, 1).certified
    with pytest.raises(ValueError, match="positive"):
        with time_limit(0):
            pass


def test_stress_on_a_cluster_gives_the_rows_of_a_local_run(tmp_path):
    pytest.importorskip("distributed")
    from solver.cluster import close, connect

    local, _ = stress.run(3, seed=11, count=1)
    client = connect(workers=1)
    try:
        remote, summary = stress.run(3, seed=11, count=1, out=tmp_path, client=client)
    finally:
        close(client)
    assert [(r.sample, r.omega_nd_im, r.true_error) for r in remote] == \
        [(r.sample, r.omega_nd_im, r.true_error) for r in local]
    assert summary["silent_failures"] == 0 and (tmp_path / "stress.csv").exists()


def test_sweep_command_runs_each_n_on_the_engine(capsys):
    pytest.importorskip("distributed")
    from solver.__main__ import main

    args = ["sweep", "--n", "2-3", "--from", "5e-6", "--to", "1e-5", "--points", "3", "--json"]
    assert main([*args, "--scheduler", "local", "--workers", "1"]) == 0
    import json

    remote = json.loads(capsys.readouterr().out)
    assert main([*args, "--scheduler", "none"]) == 0
    local = json.loads(capsys.readouterr().out)
    for n in ("2", "3"):
        assert [pt["abs_nd"] for pt in remote["curves"][n]] == [pt["abs_nd"] for pt in local["curves"][n]]
    assert main(["sweep", "--name", "bogus", "--from", "1", "--to", "2", "--scheduler", "none"]) == 2
    assert "unknown sweep quantity 'bogus'" in capsys.readouterr().err
