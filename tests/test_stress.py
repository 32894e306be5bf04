"""A small sample of the stress test runs in the suite: no silent failure, no exception."""

import pytest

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


def test_reuse_keeps_the_references_of_identical_roots_and_computes_the_rest(tmp_path, monkeypatch):
    """``run(reuse=DIR)``: a root that is the same to the last bit keeps the earlier run's true
    error and reference digits, a disk of the same radius its collocation count; a root that moved
    (here by one ulp in the earlier CSV) without a stored reference (a CSV before session ten) is
    referenced again.  The rows come out as a full run's."""
    import csv

    import numpy as np

    first, _ = stress.run(3, seed=11, count=1, out=tmp_path / "a")
    path = tmp_path / "a" / "stress.csv"
    with open(path, newline="") as fh:
        records = list(csv.DictReader(fh))
    moved = next(r for r in records if int(r["index"]) >= 0)
    moved["omega_nd_im"] = repr(float(np.nextafter(float(moved["omega_nd_im"]), np.inf)))
    for r in records:
        r.pop("reference_re"), r.pop("reference_im")
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)
    references, collocations = [], []
    real_reference, real_collocation = stress.reference_root, stress._collocation_count
    monkeypatch.setattr(stress, "reference_root", lambda *a: references.append(a) or real_reference(*a))
    monkeypatch.setattr(stress, "_collocation_count",
                        lambda *a: collocations.append(a) or real_collocation(*a))
    second, summary = stress.run(3, seed=11, count=1, out=tmp_path / "b", reuse=tmp_path / "a")
    roots = [r for r in second if r.index >= 0]
    assert len(references) == 1 and summary["references_reused"] == len(roots) - 1
    assert collocations == []                     # every disk had the earlier run's radius
    key = lambda r: (r.sample, r.index)           # noqa: E731
    for a, b in zip(sorted(first, key=key), sorted(second, key=key), strict=True):
        assert (a.true_error, a.reference_digits, a.collocation_in_disk, a.silent_failure) == \
               (b.true_error, b.reference_digits, b.collocation_in_disk, b.silent_failure)
    assert next(r for r in second if key(r) == (int(moved["sample"]), int(moved["index"]))).reused is False


def test_a_moved_root_keeps_a_stored_reference_and_its_error_is_measured_again(tmp_path, monkeypatch):
    """A root of the earlier run moved (by 1e-12 here: a change of the solver's rounding) keeps that
    run's stored reference when within REUSE_MOVE of it; its true error is measured against it.
    A stored reference 1e-6 away from the new root (another zero of D) is not taken."""
    import csv

    first, _ = stress.run(2, seed=11, count=1, out=tmp_path / "a")
    path = tmp_path / "a" / "stress.csv"
    with open(path, newline="") as fh:
        records = list(csv.DictReader(fh))
    roots = [r for r in records if int(r["index"]) >= 0]
    assert all(float(r["reference_re"]) == float(r["reference_re"]) for r in roots)   # stored
    near, far = roots[0], roots[1]
    for rec, shift, what in ((near, 1e-12, "omega_nd"), (far, 1e-12, "omega_nd"), (far, 1e-6, "reference")):
        re, im = ("omega_nd_re", "omega_nd_im") if what == "omega_nd" else ("reference_re", "reference_im")
        z = complex(float(rec[re]), float(rec[im])) * (1 + shift)
        rec[re], rec[im] = repr(z.real), repr(z.imag)
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)
    references = []
    real_reference = stress.reference_root
    monkeypatch.setattr(stress, "reference_root", lambda *a: references.append(a) or real_reference(*a))
    second, summary = stress.run(2, seed=11, count=1, out=tmp_path / "b", reuse=tmp_path / "a")
    assert len(references) == 1 and summary["references_reused"] == 1
    key = lambda r: (r.sample, r.index)           # noqa: E731
    for a, b in zip(sorted(first, key=key), sorted(second, key=key), strict=True):
        assert b.true_error == pytest.approx(a.true_error, rel=1e-6, abs=1e-18)
        assert (a.reference_re, a.reference_im) == pytest.approx((b.reference_re, b.reference_im), rel=1e-15)


def test_reuse_from_a_gzipped_csv(tmp_path, monkeypatch):
    """``run(reuse=FILE.csv.gz)``, as the run kept in ``docs/stress/``: the same references as from
    the run's directory, none computed again; a path with no CSV raises."""
    import gzip
    import shutil

    first, _ = stress.run(2, seed=11, count=1, out=tmp_path / "a")
    kept = tmp_path / "kept.csv.gz"
    with open(tmp_path / "a" / "stress.csv", "rb") as src, gzip.open(kept, "wb") as dst:
        shutil.copyfileobj(src, dst)
    monkeypatch.setattr(stress, "reference_root", lambda *a: pytest.fail("a reference computed again"))
    second, summary = stress.run(2, seed=11, count=1, out=tmp_path / "b", reuse=kept)
    roots = [r for r in first if r.index >= 0]
    assert roots and summary["references_reused"] == len(roots)
    key = lambda r: (r.sample, r.index)           # noqa: E731
    for a, b in zip(sorted(first, key=key), sorted(second, key=key), strict=True):
        assert (b.true_error, b.reference_re) == (a.true_error, a.reference_re)
        assert b.reference_im == a.reference_im
    with pytest.raises(FileNotFoundError):
        stress.run(1, seed=11, count=1, reuse=tmp_path / "missing.csv.gz")
