"""Stress test over the whole slider range: every root accurate to 1e-10 or flagged.

Random parameter sets, log-uniform over the ranges a user can reach (and, for a quarter of the
values, the corners of those ranges), every case x vessel, n = 0..30.  Each double-precision
root is compared with the mpmath determinant (:mod:`solver.mp`, independent basis) polished
from it at 30 digits.  A *silent failure* is a root reported as certified, with an error estimate
below 1e-10, whose true relative error exceeds 1e-10 — the goal is none.  The number of roots in
the disk searched (argument principle) is compared with the independent Chebyshev collocation
(:mod:`solver.spectral`) wherever that converges: a missed root would show there.
"""

from __future__ import annotations

import csv
import gzip
import math
import time
import traceback
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from .modes import find_modes
from .mp import polish_root_mp
from .params import CASES, VESSELS, ParameterError, Parameters
from .system import build_stack

#: name -> (low, high, log-uniform?) ; radii are generated from a1 and relative thicknesses
RANGES: dict[str, tuple[float, float, bool]] = {
    "a1": (1e-6, 100e-6, True),
    "ring": (0.01, 1.0, True),        # (a2 - a1) / a1
    "gap": (0.02, 3.0, True),         # (a3 - a2) / a1
    "wall": (0.01, 1.0, True),        # (a4 - a3) / a1
    "E1": (1e4, 1e11, True), "E2": (1e4, 1e11, True),
    "eta1": (1e-4, 10.0, True), "eta2": (1e-4, 10.0, True),
    "c1": (100.0, 5000.0, True), "c2": (100.0, 5000.0, True),
    "rho_f1": (500.0, 2000.0, False), "rho_f2": (500.0, 2000.0, False),
    "rho_s1": (500.0, 8000.0, False), "rho_s2": (500.0, 8000.0, False),
    "poisson1": (0.0, 0.49, False), "poisson2": (0.0, 0.49, False),
}
TOLERANCE = 1e-10
#: precisions of the mpmath reference, each tried where the one before fails (up to twice its
#: digits): the plain-Bessel determinant can lose 60-220 digits to cancellation (oscillatory roots
#: with |Omega| 1e4-1e5; seed 905, sample 62: |D| ~ 1e-215 of its entries, 0 at 120 and 190 digits,
#: resolved at 240); 10 s - 5 min a root at 120 digits, ~2-4 min at 360
REFERENCE_DIGITS = (30, 120, 360)


def random_case(rng: np.random.Generator, corner_fraction: float = 0.25):
    """(Parameters, case, vessel, n) drawn from :data:`RANGES`."""
    v = {}
    for name, (lo, hi, log) in RANGES.items():
        u = rng.random()
        if rng.random() < corner_fraction:
            u = float(rng.integers(0, 2))
        v[name] = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))) if log else lo + u * (hi - lo)
    a1 = v.pop("a1")
    a2 = a1 * (1 + v.pop("ring"))
    a3 = a2 + a1 * v.pop("gap")
    a4 = a3 + a1 * v.pop("wall")
    p = Parameters(a1=a1, a2=a2, a3=a3, a4=a4, **v)
    case = CASES[int(rng.integers(0, 3))]
    vessel = VESSELS[int(rng.integers(0, 2))]
    n = int(rng.integers(0, 31))
    return p, case, vessel, n


@dataclass
class Row:
    sample: int
    case: str
    vessel: str
    n: int
    index: int
    omega_nd_re: float
    omega_nd_im: float
    kind: str
    certified: bool
    error_estimate: float
    true_error: float
    reference_digits: int
    flagged: bool
    silent_failure: bool
    duplicate: bool
    in_disk: int
    collocation_in_disk: int
    seconds: float
    exception: str
    parameters: str
    search_radius: float = math.nan   # nondimensional radius of the disk counted (not in old CSVs)
    reused: bool = False              # the reference kept from ``run(reuse=...)``
    reference_re: float = math.nan    # the mpmath reference root, rounded to a double (not in old CSVs)
    reference_im: float = math.nan


def check_sample(s: int, p: Parameters, case: str, vessel: str, n: int, count: int,
                 previous: list[Row] | None = None) -> list[Row]:
    """The rows of sample ``s``: each double-precision root against the mpmath reference, the
    root count against the collocation (pure: runs on a cluster worker as well as here).

    ``previous``: this sample's rows of an earlier run (:func:`run` ``reuse``).  A root whose
    parameters and double-precision value are the same to the last bit keeps that run's true error
    and reference digits (the reference is the same mpmath polish from the same start, so it would
    come out the same).  A root that moved, by at most :data:`REUSE_MOVE` of its size, keeps the
    earlier run's reference where the CSV holds it (runs since session ten) and agrees on at
    least :data:`REUSE_DIGITS` digits: the same zero of D, so the same mpmath root; its true
    error is measured again against it.  The collocation count is kept where the disk's radius is
    the same to the last bit.  Anything else is computed."""
    rows: list[Row] = []
    # every digit: a root can be recomputed from the CSV (at 6 digits, sample 142's root moved
    # by 5e-6 and looked wrong against a 180-digit reference)
    params = ";".join(f"{k}={float(v)!r}" for k, v in p.as_dict().items())
    old = {r.index: r for r in previous or () if r.parameters == params and r.index >= 0}
    t0 = time.perf_counter()
    try:
        ms = find_modes(p, case, vessel, n, count, high_precision=False)
        dt = time.perf_counter() - t0
        stack = build_stack(p, case, vessel)
        same_disk = [r for r in old.values() if r.search_radius == ms.search_radius]
        col = same_disk[0].collocation_in_disk if same_disk else \
            _collocation_count(p, case, vessel, n, ms.search_radius / p.time_scale)
        zs = [m.Omega for m in ms.modes]
        for m in ms.modes:
            was = old.get(m.index)
            ref = _kept_reference(was, m.Omega)
            reused = ref is not None
            if reused:
                digits = was.reference_digits
                same = complex(was.omega_nd_re, was.omega_nd_im) == m.Omega
                err = was.true_error if same else abs(ref - m.Omega) / abs(ref)
            else:
                ref, digits = reference_root(stack, n, m.Omega)
                err = abs(ref - m.Omega) / abs(ref) if ref is not None else math.inf
            ref_re, ref_im = (ref.real, ref.imag) if ref is not None and not math.isnan(ref.real) \
                else (math.nan, math.nan)
            flagged = (not m.certified) or m.error_estimate > TOLERANCE
            dup = sum(abs(z - m.Omega) <= 1e-8 * abs(m.Omega) for z in zs) > 1
            rows.append(Row(s, case, vessel, n, m.index, m.Omega.real, m.Omega.imag, m.kind,
                            m.certified, m.error_estimate, err, digits, flagged,
                            (not flagged) and not err <= TOLERANCE, dup, ms.roots_in_disk, col,
                            dt / max(len(zs), 1), "", params, ms.search_radius, reused, ref_re, ref_im))
        if len(ms.modes) < count:
            rows.append(Row(s, case, vessel, n, len(ms.modes), math.nan, math.nan, "", False, math.nan,
                            math.nan, 0, True, False, False, ms.roots_in_disk, col, dt,
                            "fewer roots than asked", params, ms.search_radius))
    except (ParameterError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        rows.append(Row(s, case, vessel, n, -1, math.nan, math.nan, "", False, math.nan, math.nan, 0,
                        True, False, False, -1, -1, time.perf_counter() - t0,
                        f"{type(exc).__name__}: {exc}".replace("\n", " ")[:300], params))
    except Exception as exc:   # noqa: BLE001 - a stress test records every failure
        rows.append(Row(s, case, vessel, n, -1, math.nan, math.nan, "", False, math.nan, math.nan, 0,
                        True, False, False, -1, -1, time.perf_counter() - t0,
                        traceback.format_exception_only(exc)[-1].strip()[:300], params))
    return rows


#: a moved root keeps an earlier run's stored reference within this relative distance of it...
REUSE_MOVE = 1e-8
#: ... when that reference agreed on at least this many digits at two precisions
REUSE_DIGITS = 17


def _kept_reference(was: Row | None, z: complex) -> complex | None:
    """The earlier run's reference for root ``z`` (:func:`check_sample`), or None: complex(nan,
    nan) when ``z`` is that run's root to the last bit but the CSV predates stored references."""
    if was is None or not math.isfinite(was.true_error):
        return None
    ref = complex(was.reference_re, was.reference_im)
    if complex(was.omega_nd_re, was.omega_nd_im) == z:
        return ref if math.isfinite(ref.real) else complex(math.nan, math.nan)
    near = math.isfinite(ref.real) and abs(z - ref) <= REUSE_MOVE * abs(ref)
    if near and was.reference_digits >= REUSE_DIGITS:
        return ref
    return None


def reference_root(stack, n: int, z: complex) -> tuple[complex | None, int]:
    """The mpmath root next to the double-precision root ``z`` and the digits two precisions agree
    on, at the first of :data:`REFERENCE_DIGITS` that succeeds; (None, 0) if none does."""
    for i, dps in enumerate(REFERENCE_DIGITS):
        ref, digits = polish_root_mp(stack, n, z, dps, max_digits=None if i == 0 else 2 * dps)
        if ref is not None:
            return ref, digits
    return None, 0


def rereference(out: Path) -> dict:
    """Recompute the reference of every root of ``out``/stress.csv that has none (a run made with
    fewer :data:`REFERENCE_DIGITS`), rewrite the CSV and ``summary.txt``; returns the summary."""
    rows = load_rows(out / "stress.csv")
    for r in rows:
        if r.index < 0 or r.exception or math.isfinite(r.true_error):
            continue
        values = {k: float(v) for k, v in (item.split("=") for item in r.parameters.split(";"))}
        stack = build_stack(Parameters(**values), r.case, r.vessel)
        z = complex(r.omega_nd_re, r.omega_nd_im)
        ref, r.reference_digits = reference_root(stack, r.n, z)
        r.true_error = abs(ref - z) / abs(ref) if ref is not None else math.inf
        if ref is not None:
            r.reference_re, r.reference_im = ref.real, ref.imag
        r.silent_failure = (not r.flagged) and not r.true_error <= TOLERANCE
    with open(out / "stress.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(Row.__dataclass_fields__))
        writer.writeheader()
        for r in rows:
            writer.writerow(asdict(r))
    summary = summarize(rows, len({r.sample for r in rows}))
    (out / "summary.txt").write_text(format_summary(summary))
    return summary


def _results(samples: list[tuple], count: int, client: Any,
             previous: dict[int, list[Row]]) -> Iterator[list[Row]]:
    """Rows of every sample, in order here or as they complete on the cluster (a bounded number
    of samples in flight, so 100,000 samples do not all sit in the scheduler at once)."""
    if client is None:
        for args in samples:
            yield check_sample(*args, count, previous.get(args[0]))
        return
    from distributed import as_completed

    def submit(a):
        return client.submit(check_sample, *a, count, previous.get(a[0]), pure=False)

    window = 4 * max(1, sum(client.nthreads().values()))
    todo = iter(samples)
    running = as_completed([submit(a) for a in islice(todo, window)])
    for future in running:
        yield future.result()
        future.release()
        for a in islice(todo, 1):
            running.add(submit(a))


def run(samples: int, seed: int = 0, count: int = 2, out: Path | None = None,
        progress=None, client: Any = None, reuse: Path | None = None) -> tuple[list[Row], dict]:
    """Run the stress test; write ``stress.csv`` (row by row, so an interrupted run keeps what it
    did) and ``summary.txt`` to ``out`` if given.  ``client``: a Dask distributed client
    (:func:`solver.cluster.connect`) to spread the samples over its workers; None runs here.
    The samples are drawn here from ``seed``, so both give the same rows (in another order).
    ``reuse``: an earlier run of the same seed (its directory, or its CSV, plain or gzipped:
    :func:`reuse_csv`); its references and collocation
    counts are kept where a root (a disk) is the same to the last bit, and its stored references
    where a root moved by rounding (:func:`check_sample`): a change of the solver that keeps its
    results is checked in minutes (the references were 83 % of the time of 25 samples, the
    collocation 15 %, the solver 2 %), and once a run has stored every reference, so is one that
    moves them by rounding."""
    previous: dict[int, list[Row]] = {}
    if reuse is not None:
        for r in load_rows(reuse_csv(Path(reuse))):
            previous.setdefault(r.sample, []).append(r)
    rng = np.random.default_rng(seed)
    drawn = [(s, *random_case(rng)) for s in range(samples)]
    rows: list[Row] = []
    writer = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        fh = open(out / "stress.csv", "w", newline="")   # noqa: SIM115 - closed below
        writer = csv.DictWriter(fh, fieldnames=list(Row.__dataclass_fields__))
        writer.writeheader()
    for done, sample_rows in enumerate(_results(drawn, count, client, previous), 1):
        rows += sample_rows
        if writer is not None:
            for r in sample_rows:
                writer.writerow(asdict(r))
            fh.flush()
        if progress:
            progress(done, samples)
    rows.sort(key=lambda r: (r.sample, r.index))
    summary = summarize(rows, samples)
    if out is not None:
        fh.close()
        (out / "summary.txt").write_text(format_summary(summary))
    return rows, summary


def _collocation_count(p, case, vessel, n, radius_omega) -> int:
    """Roots in the disk by the independent collocation (-1 when it does not converge there)."""
    import warnings

    from .spectral import count_roots_in_disk

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            return count_roots_in_disk(p, case, vessel, n, radius_omega, points=max(24, n + 14))
        except (RuntimeWarning, ValueError, ArithmeticError, np.linalg.LinAlgError):
            return -1


EPS = float(np.finfo(float).eps)


def summarize(rows: list[Row], samples: int) -> dict:
    roots = [r for r in rows if r.index >= 0 and not r.exception]
    errs = np.array([r.true_error for r in roots if math.isfinite(r.true_error)])
    worst = max(roots, key=lambda r: r.true_error if math.isfinite(r.true_error) else -1, default=None)
    ratios = np.array([r.error_estimate / max(r.true_error, EPS) for r in roots
                       if math.isfinite(r.true_error) and math.isfinite(r.error_estimate)])
    return {
        "samples": samples,
        "roots": len(roots),
        "fraction_10_digits": float(np.mean(errs <= TOLERANCE)) if errs.size else math.nan,
        "median_error": float(np.median(errs)) if errs.size else math.nan,
        "worst_error": float(errs.max()) if errs.size else math.nan,
        "worst_where": (f"sample {worst.sample}: {worst.case}/{worst.vessel} n={worst.n} index {worst.index} "
                        f"Omega={complex(worst.omega_nd_re, worst.omega_nd_im):.6g} ({worst.parameters})")
        if worst else "",
        # calibration of the error estimate: true errors below 2 eps are the double's own rounding
        "estimate_below_error": sum(1 for r in roots if math.isfinite(r.true_error)
                                    and r.true_error > 2 * EPS and r.error_estimate < r.true_error),
        "estimate_ratio_median": float(np.median(ratios)) if ratios.size else math.nan,
        "estimate_ratio_min": float(ratios.min()) if ratios.size else math.nan,
        "flagged": sum(r.flagged for r in rows),
        "silent_failures": sum(r.silent_failure for r in rows),
        "duplicates": sum(r.duplicate for r in rows),
        "missing_roots": sum(1 for r in rows if r.exception == "fewer roots than asked"),
        "samples_collocation_converged": len({r.sample for r in rows if r.collocation_in_disk >= 0}),
        "samples_count_disagrees": len({r.sample for r in rows if r.collocation_in_disk >= 0
                                        and r.collocation_in_disk != r.in_disk}),
        "exceptions": sum(1 for r in rows if r.exception and r.exception != "fewer roots than asked"),
        "references_reused": sum(r.reused for r in rows),
        "mean_seconds_per_root": float(np.mean([r.seconds for r in roots])) if roots else math.nan,
        "max_seconds_per_root": float(np.max([r.seconds for r in roots])) if roots else math.nan,
    }


def reuse_csv(path: Path) -> Path:
    """The CSV of an earlier run: ``path/stress.csv`` for a directory, else ``path`` itself (a
    ``.csv``, or a ``.csv.gz`` as kept in ``docs/stress/``).  Raises FileNotFoundError."""
    csv_path = path / "stress.csv" if path.is_dir() else path
    if not csv_path.is_file():
        raise FileNotFoundError(f"no stress CSV at {csv_path}")
    return csv_path


def load_rows(path: Path) -> list[Row]:
    """Rows of a ``stress.csv`` (``.csv.gz``: gzipped) (to merge runs made in parallel with
    different seeds, to reuse an earlier run's references)."""
    types = {f: t for f, t in Row.__annotations__.items()}
    rows = []
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as fh:
        for rec in csv.DictReader(fh):
            vals = {}
            for k, v in rec.items():   # a CSV of an older run may lack the newer columns
                t = types[k]
                vals[k] = (v == "True") if t == "bool" else int(v) if t == "int" else \
                    float(v) if t == "float" else v
            rows.append(Row(**vals))
    return rows


def format_summary(s: dict) -> str:
    lines = ["stress test: double-precision roots against a 30-digit mpmath determinant"]
    for key, value in s.items():
        lines.append(f"  {key:30s} {value:.3g}" if isinstance(value, float) else f"  {key:30s} {value}")
    return "\n".join(lines) + "\n"
