"""A small sample of the stress test runs in the suite: no silent failure, no exception."""

from solver import stress


def test_stress_sample(tmp_path):
    rows, summary = stress.run(4, seed=11, count=1, out=tmp_path)
    assert summary["silent_failures"] == 0
    assert summary["exceptions"] == 0
    assert summary["duplicates"] == 0
    assert summary["samples_count_disagrees"] == 0
    assert (tmp_path / "stress.csv").exists() and (tmp_path / "summary.txt").exists()
    assert all(r.true_error <= 1e-10 or r.flagged for r in rows if r.index >= 0)


def test_random_cases_are_valid_and_cover_the_configurations():
    import numpy as np

    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(200):
        p, case, vessel, n = stress.random_case(rng)
        assert p.a1 < p.a2 < p.a3 < p.a4 and 0 <= n <= 30
        seen.add((case, vessel))
    assert len(seen) == 6
