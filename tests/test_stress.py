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


def test_rereference_fills_in_a_missing_reference(tmp_path):
    """A root without a reference (true error inf: the run's precisions all failed) counts as a
    silent failure; ``rereference`` recomputes it (here the reference the run had, removed) and
    rewrites the CSV and the summary."""
    import csv
    import math

    rows, summary = stress.run(2, seed=11, count=1, out=tmp_path)
    target = next(r for r in rows if r.index >= 0 and not r.flagged)
    with open(tmp_path / "stress.csv", newline="") as fh:
        records = list(csv.DictReader(fh))
    for rec in records:
        if int(rec["sample"]) == target.sample and int(rec["index"]) == target.index:
            rec["true_error"], rec["silent_failure"], rec["reference_digits"] = "inf", "True", "0"
    with open(tmp_path / "stress.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)
    assert stress.summarize(stress.load_rows(tmp_path / "stress.csv"), 2)["silent_failures"] == 1
    again = stress.rereference(tmp_path)
    assert again["silent_failures"] == 0
    fixed = next(r for r in stress.load_rows(tmp_path / "stress.csv")
                 if r.sample == target.sample and r.index == target.index)
    assert math.isclose(fixed.true_error, target.true_error, rel_tol=1e-6, abs_tol=1e-18)
    assert fixed.reference_digits == target.reference_digits
    assert "silent_failures                0" in (tmp_path / "summary.txt").read_text()
