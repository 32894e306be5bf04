"""Command line: ``python -m solver modes|table2 ...`` (``python -m solver -h`` for help).

Bad input exits with status 2 and one line naming the parameter and the rule it breaks.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from . import stack as stack_mod
from .maps import QUANTITIES as MAP_QUANTITIES
from .modes import find_modes
from .params import CASES, N_MAX, VESSELS, ParameterError, Parameters, names, preset
from .reference import TABLE2, TABLE2_MISPRINTS, TABLE2_TOLERANCE


class UsageError(Exception):
    """Bad command-line input (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, status 2, no usage dump
        raise UsageError(message)


def parse_n(text: str) -> list[int]:
    """'2', '0-10' or '1,3,5' -> list of n."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                lo, hi = part.split("-", 1) if not part.startswith("-") else (part, "")
                lo_i, hi_i = int(lo), int(hi)
                if hi_i < lo_i:
                    raise UsageError(f"n range must be increasing (got --n {text})")
                out.extend(range(lo_i, hi_i + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise UsageError(f"n must be a non-negative integer, a range a-b or a list a,b,c (got --n {text})") \
            from None
    if any(n < 0 for n in out):
        raise UsageError(f"n must be a non-negative integer (got --n {text})")
    if any(n > 200 for n in out):
        raise UsageError(f"n must be at most 200 (got --n {text})")
    return sorted(set(out))


def parse_sets(preset_name: str, sets: list[str]) -> Parameters:
    p = preset(preset_name)
    changes: dict[str, float] = {}
    for item in sets:
        if "=" not in item:
            raise UsageError(f"--set takes NAME=VALUE (got {item!r})")
        key, value = item.split("=", 1)
        key = key.strip()
        if key not in names():
            raise UsageError(f"unknown parameter {key!r} in --set; known: {', '.join(names())}")
        try:
            changes[key] = float(value)
        except ValueError:
            raise UsageError(f"{key} must be a number (got {value!r})") from None
    return p.replace(**changes)


def configuration(args):
    """(find_modes' leading arguments, a JSON description) of --stack or --case/--vessel."""
    if getattr(args, "stack", None):
        if os.path.exists(args.stack) or args.stack.endswith(".json"):
            if args.set or args.preset != "paper":
                raise UsageError("--set and --preset apply to the paper's parameters, not to a --stack file")
            st = stack_mod.load(args.stack)
        else:
            st = stack_mod.preset(args.stack, parse_sets(args.preset, args.set))
        info = {"stack": st.as_dict(), "stack_name": st.name}
    else:
        p = parse_sets(args.preset, args.set)
        st = stack_mod.paper(p, args.case, args.vessel)
        info = {"parameters": p.as_json(), "case": args.case, "vessel": args.vessel, "preset": args.preset}
    info.update(nu_reference=st.nu, nu_source=st.nu_source(), length_scale=st.length)
    return st, info


def _stack_option(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("--stack", default=None, metavar="FILE.json|PRESET",
                     help="any concentric stack: a JSON file (see examples/) or a preset "
                     f"({', '.join(stack_mod.EXAMPLES)}); replaces --case and --vessel")


def _common(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("--preset", default="paper", help="parameter preset (paper, water, glycerol, ...)")
    sub.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="override one SI parameter, e.g. --set eta2=0.002 (repeatable)")
    sub.add_argument("--json", action="store_true", help="machine-readable output")


def _engine(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("--scheduler", default="local",
                     help="Dask scheduler address (tcp://host:8786), 'local' for an embedded cluster of "
                     "worker processes (default; $MICRODISK_SCHEDULER overrides it), or 'none' to run "
                     "in this process")
    sub.add_argument("--workers", type=int, default=None,
                     help="worker processes of the embedded cluster (default: one per core)")


def _client(args):
    """The Dask client the batch command runs on (None: in this process)."""
    if args.scheduler == "none":
        return None
    from .cluster import connect

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"workers must be at least 1 (got --workers {args.workers})")
    return connect(None if args.scheduler == "local" else args.scheduler, args.workers)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m solver", description=__doc__.splitlines()[0])
    subs = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    m = subs.add_parser("modes", help="eigenfrequencies of one configuration")
    m.add_argument("--case", default="both", choices=CASES)
    m.add_argument("--vessel", default="rigid", choices=VESSELS)
    _stack_option(m)
    m.add_argument("--n", default="0-10", help="2, 0-10 or 1,3,5")
    m.add_argument("--count", type=int, default=1, help="roots per n (lowest |omega| first)")
    m.add_argument("--precision", type=int, default=None,
                   help="polish every root with an mpmath determinant at this many digits and "
                   "more, until two runs agree; the digits reported are those they share (about "
                   "10 fewer than asked)")
    m.add_argument("--tol", type=float, default=1e-11,
                   help="relative error wanted (default 1e-11); a root whose double-precision error "
                   "estimate exceeds it is polished in mpmath (a plot needs ~1e-6)")
    _common(m)
    t = subs.add_parser("table2", help="the paper's Table 2 beside the computed values")
    t.add_argument("--json", action="store_true")
    f = subs.add_parser("field", help="one field of a mode on a Cartesian grid (.npz, optional .png)")
    f.add_argument("--case", default="both", choices=CASES)
    f.add_argument("--vessel", default="rigid", choices=VESSELS)
    _stack_option(f)
    f.add_argument("--n", type=int, default=2)
    f.add_argument("--index", type=int, default=0, help="root number for that n (0 = lowest |omega|)")
    f.add_argument("--quantity", default="vorticity", help="a field name; 'list' prints them")
    f.add_argument("--grid", type=int, default=200, help="points per side")
    f.add_argument("--phase", type=float, default=None,
                   help="real field at phase omega t (rad); default: complex amplitude")
    f.add_argument("--out", default="field.npz")
    f.add_argument("--png", action="store_true", help="also write a quick-look picture beside --out")
    f.add_argument("--member", default=None, choices=("cos", "sin"),
                   help="member of the degenerate pair (default: cos; with --fem the mode's own)")
    f.add_argument("--fem", action="store_true",
                   help="the finite-element field (scikit-fem) of the mode nearest the exact root")
    f.add_argument("--eccentricity", type=float, default=None,
                   help="with --fem: ring shift along x as a fraction e/gap of the outer fluid's gap")
    f.add_argument("--ellipticity", type=float, default=None, metavar="B_OVER_A",
                   help="with --fem: ring semi-axis ratio b/a (area-preserving squeeze)")
    f.add_argument("--refine", type=float, default=None, help="with --fem: mesh refinement (default 1)")
    f.add_argument("--preset", default="paper")
    f.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    s = subs.add_parser("stress", help="random parameter sets over the slider ranges vs mpmath")
    s.add_argument("--samples", type=int, default=100)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--count", type=int, default=2, help="roots per sample")
    s.add_argument("--out", default="stress-out")
    s.add_argument("--rereference", action="store_true",
                   help="no new samples: reference the roots of OUT/stress.csv that have none, at "
                        "higher precision, and rewrite it and its summary")
    s.add_argument("--reuse", metavar="DIR|CSV",
                   help="an earlier run of the same seed (its directory, or its stress CSV, .csv or "
                        ".csv.gz as in docs/stress/): its references and collocation counts are "
                        "kept for roots (disks) that are the same to the last bit, its stored "
                        "references (runs since session ten) for roots that moved by rounding")
    _engine(s)
    w = subs.add_parser("sweep", help="follow roots through a parameter range by continuation (Figs 3, 4)")
    w.add_argument("--case", default="both", choices=CASES)
    w.add_argument("--vessel", default="rigid", choices=VESSELS)
    w.add_argument("--n", default="2", help="2, 0-10 or 1,3,5: one continuation per n, in parallel")
    w.add_argument("--index", type=int, default=0, help="root number for each n (0 = lowest |omega|)")
    w.add_argument("--name", default="gap",
                   help="parameter (a3, E2, eta2, ...) or derived quantity (gap, ring_thickness, E2/E1, eta)")
    w.add_argument("--from", dest="lo", type=float, required=True, help="first value (SI)")
    w.add_argument("--to", dest="hi", type=float, required=True, help="last value (SI)")
    w.add_argument("--points", type=int, default=25)
    w.add_argument("--linear", action="store_true", help="linear spacing (default: logarithmic)")
    _common(w)
    _engine(w)
    g = subs.add_parser("map", help="one root over a grid of two parameters (continuation along rows)")
    g.add_argument("--case", default="both", choices=CASES)
    g.add_argument("--vessel", default="elastic", choices=VESSELS)
    g.add_argument("--n", type=int, default=2)
    g.add_argument("--index", type=int, default=0, help="root number (0 = lowest |omega|)")
    g.add_argument("--x", required=True, metavar="NAME:FROM:TO:POINTS[:lin]",
                   help="the columns, e.g. gap:1e-6:20e-6:12 (log spacing unless ':lin')")
    g.add_argument("--y", required=True, metavar="NAME:FROM:TO:POINTS[:lin]",
                   help="the rows, e.g. E2/E1:1:1e3:10")
    g.add_argument("--quantity", default="natural_frequency", choices=list(MAP_QUANTITIES),
                   help="what the printed table shows")
    g.add_argument("--csv", default=None, help="write every point to this CSV file")
    g.add_argument("--npz", default=None, help="write the arrays to this .npz file")
    _common(g)
    _engine(g)
    b = subs.add_parser("bench", help="run time against error of every method (table + Pareto plot)")
    b.add_argument("--out", default="bench-out")
    e = subs.add_parser("fem", help="finite-element modes (scikit-fem): eccentric or elliptic ring too")
    e.add_argument("--case", default="both", choices=CASES)
    e.add_argument("--vessel", default="rigid", choices=VESSELS)
    _stack_option(e)
    e.add_argument("--count", type=int, default=6, help="modes nearest the target (default 6)")
    e.add_argument("--eccentricity", type=float, default=0.0,
                   help="ring shift along x as a fraction e/gap of the outer fluid's gap, in (-1, 1)")
    e.add_argument("--ellipticity", type=float, default=1.0, metavar="B_OVER_A",
                   help="ring semi-axis ratio b/a (area-preserving squeeze), > 0")
    e.add_argument("--target", default=None, metavar="OMEGA_ND",
                   help="nondimensional Omega to look near, e.g. 1.5 or 0.04j (default: the lowest |Omega|)")
    e.add_argument("--refine", type=float, default=1.0, help="mesh refinement factor (0.25 to 8)")
    e.add_argument("--n", type=int, default=None, dest="n_hint", metavar="N",
                   help="the circumferential number wanted: the mesh is sized for it (at refine 1 every "
                        "Table 2 root to 1e-4)")
    _common(e)
    return parser


def cmd_modes(args) -> int:
    st, info = configuration(args)
    ns = parse_n(args.n)
    if args.count < 1 or args.count > 50:
        raise UsageError(f"count must be between 1 and 50 (got --count {args.count})")
    if args.precision is not None and not 17 <= args.precision <= 200:
        raise UsageError(f"precision must be between 17 and 200 digits (got --precision {args.precision})")
    if not 1e-30 <= args.tol < 1e-2:
        raise UsageError(f"tol must be between 1e-30 and 1e-2 (got --tol {args.tol:g})")
    t0 = time.perf_counter()
    sets = [find_modes(st, n, args.count,
                       high_precision=True if args.precision else None, digits=args.precision,
                       tol=args.tol)
            for n in ns]
    elapsed = time.perf_counter() - t0
    modes = [m for s in sets for m in s.modes]
    if args.json:
        out = {**info, "timing_s": elapsed, "tol": args.tol,
               "certified": all(s.certified for s in sets),
               "notes": [f"n={s.n}: {note}" for s in sets for note in s.notes],
               "modes": [m.as_dict() for m in modes]}
        print(json.dumps(out, indent=1))
        return 0
    where = (f"stack={st.name}" if "stack" in info
             else f"case={args.case} vessel={args.vessel} preset={args.preset}")
    print(f"{where}  (Omega = omega L^2/nu, L = {st.length:.4g} m, nu = {st.nu:.4g} m^2/s: "
          f"{st.nu_source()})")
    print(f"{'n':>3} {'#':>2} {'Re Omega':>14} {'Im Omega':>14} {'|Omega|':>12} {'f (Hz)':>11} "
          f"{'zeta':>8} {'kind':>11} {'cert':>4} {'err':>7}")
    for m in modes:
        print(f"{m.n:3d} {m.index:2d} {m.Omega.real:14.8g} {m.Omega.imag:14.8g} {m.abs_nd:12.7g} "
              f"{m.frequency_hz:11.4g} {m.damping_ratio:8.4f} {m.kind:>11} "
              f"{'yes' if m.certified else 'NO':>4} {m.error_estimate:7.1e}")
    for m in modes:
        if m.digits:
            print(f"n={m.n} #{m.index}: Omega = {m.digits}  ({m.precision}: two mpmath runs agree to "
                  f"{m.precision[2:]} digits)")
    for s in sets:
        for note in s.notes:
            print(f"note n={s.n}: {note}")
    print(f"{len(modes)} roots in {elapsed:.3f} s")
    return 0


def table2_rows() -> list[dict]:
    p = preset("paper")
    rows = []
    for case, entries in TABLE2.items():
        for n, printed in entries.items():
            ms = find_modes(p, case, "rigid", n, 1, high_precision=False)   # 1e-3 comparison
            m = ms.modes[0]
            dev = m.abs_nd - printed
            note = TABLE2_MISPRINTS.get((case, n), "")
            rows.append({"case": case, "n": n, "printed": printed, "computed": m.abs_nd,
                         "omega_nd_re": m.Omega.real, "omega_nd_im": m.Omega.imag,
                         "kind": m.kind, "deviation": dev, "certified": ms.certified,
                         "within_tolerance": abs(dev) <= TABLE2_TOLERANCE, "note": note})
    return rows


def cmd_table2(args) -> int:
    t0 = time.perf_counter()
    rows = table2_rows()
    elapsed = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"tolerance": TABLE2_TOLERANCE, "timing_s": elapsed, "rows": rows}, indent=1))
        return 0
    print("Table 2 (rigid vessel, paper preset: E1 = 2 MPa, c = 1500 m/s): |omega| a1^2/nu")
    print(f"{'case':>7} {'n':>3} {'printed':>9} {'computed':>12} {'deviation':>10} {'kind':>11}  note")
    for r in rows:
        flag = "" if r["within_tolerance"] else "  <-- "
        print(f"{r['case']:>7} {r['n']:3d} {r['printed']:9.3f} {r['computed']:12.6f} {r['deviation']:10.2e} "
              f"{r['kind']:>11}{flag}{r['note']}")
    bad = [r for r in rows if not r["within_tolerance"] and not r["note"]]
    print(f"{len(rows)} entries, {len(rows) - len(bad)} within {TABLE2_TOLERANCE:g} or explained; "
          f"all certified: {all(r['certified'] for r in rows)}; {elapsed:.2f} s")
    return 0


def cmd_field(args) -> int:
    import numpy as np

    from .fields import QUANTITIES, mode_shape

    if args.quantity == "list":
        for name, q in QUANTITIES.items():
            print(f"{name:24s} {q.label} [{q.unit or '-'}] ({q.where})")
        return 0
    if args.quantity not in QUANTITIES:
        raise UsageError(f"quantity must be one of {', '.join(QUANTITIES)} (got {args.quantity!r})")
    if not 8 <= args.grid <= 2000:
        raise UsageError(f"grid must be between 8 and 2000 points (got --grid {args.grid})")
    if args.index < 0 or args.index > 49:
        raise UsageError(f"index must be between 0 and 49 (got --index {args.index})")
    fem_only = [name for name in ("eccentricity", "ellipticity", "refine") if getattr(args, name) is not None]
    if fem_only and not args.fem:
        raise UsageError(f"--{fem_only[0]} needs --fem (the exact solution is concentric)")
    if args.fem:
        from .fem import FIELD_QUANTITIES  # no scikit-fem needed to import it

        if args.quantity not in FIELD_QUANTITIES:
            raise UsageError(f"quantity {args.quantity!r} is not available with --fem (the finite elements "
                             f"give {', '.join(FIELD_QUANTITIES)})")
    st, info = configuration(args)
    ms = find_modes(st, parse_n(str(args.n))[0], args.index + 1)
    if len(ms.modes) <= args.index:
        raise UsageError(f"only {len(ms.modes)} roots found for n={args.n}")
    mode = ms.modes[args.index]
    if args.fem:
        return _fem_field(args, st, info, mode)
    shape = mode_shape(st, mode)
    if args.phase is not None and not shape.oscillates:
        raise UsageError("phase: this mode is overdamped (it decays without oscillating): it has no phase")
    g = shape.grid(args.quantity, args.grid, args.phase, member=args.member or "cos")
    np.savez(args.out, x=g.x, y=g.y, region=g.region, omega=np.complex128(mode.omega),
             n=np.int64(mode.n), omega_nd=np.complex128(mode.Omega),
             configuration=np.str_(json.dumps(info)), **{args.quantity: g.values})
    print(f"n={mode.n} index={mode.index} omega={mode.omega:.6g} rad/s ({mode.kind}), "
          f"|omega| L^2/nu={mode.abs_nd:.6g}; {args.quantity} on {args.grid}x{args.grid} -> {args.out}")
    if args.png:
        png = args.out.rsplit(".", 1)[0] + ".png"
        m = shape.mode
        _quicklook(g, png, shape.outlines(0.1, member=args.member or "cos"),
                   f"n={m.n}, root {m.index}: omega L^2/nu = {m.Omega:.5g} ({m.kind})")
        print(f"picture -> {png}")
    return 0


def _fem_field(args, st, info: dict, exact) -> int:
    """``field --fem``: the finite-element mode labelled n nearest the exact root ``exact`` (the
    target; with --eccentricity / --ellipticity the geometry moves it), its member, on the grid."""
    import numpy as np

    try:
        import skfem  # noqa: F401

        from .fem import fem_modes
    except ImportError:
        raise UsageError("field --fem needs scikit-fem: pip install 'microdisk[fem]'") from None
    e = 0.0 if args.eccentricity is None else args.eccentricity
    b = 1.0 if args.ellipticity is None else args.ellipticity
    refine = 1.0 if args.refine is None else args.refine
    result = fem_modes(st, count=2, target=exact.Omega, refine=refine, eccentricity=e, ellipticity=b,
                       n_hint=exact.n, fields=True)
    found = [i for i, m in enumerate(result.modes)
             if m.n == exact.n and (args.member is None or args.member in result.members(i))]
    if not found:
        seen = ", ".join(f"n={m.n} ({m.member})" for m in result.modes) or "none"
        want = f"n={exact.n}" + (f" with a {args.member} member" if args.member else "")
        raise UsageError(f"no finite-element mode labelled {want} near the exact root {exact.Omega:.6g} "
                         f"(found {seen}): try a finer --refine or another --member")
    pos = min(found, key=lambda i: abs(result.modes[i].Omega - exact.Omega))
    fm = result.modes[pos]
    member = args.member or result.members(pos)[0]
    if args.phase is not None and fm.kind == "overdamped":
        raise UsageError("phase: this mode is overdamped (it decays without oscillating): it has no phase")
    g = result.field(pos, args.quantity, args.grid, args.phase, member)
    np.savez(args.out, x=g.x, y=g.y, region=g.region, omega=np.complex128(fm.omega),
             n=np.int64(fm.n), omega_nd=np.complex128(fm.Omega),
             configuration=np.str_(json.dumps(info)), **{args.quantity: g.values},
             method=np.str_("fem"), dof=np.int64(result.dof), eccentricity=np.float64(e),
             ellipticity=np.float64(b), refine=np.float64(refine), member=np.str_(member),
             n_purity=np.float64(fm.n_purity), multiplicity=np.int64(fm.multiplicity),
             exact_omega_nd=np.complex128(exact.Omega), timing_s=np.float64(result.timing_s))
    print(f"finite elements ({result.dof} dof, e/gap={e:g}, b/a={b:g}, refine {refine:g}): n={fm.n} "
          f"{member} member, omega={fm.omega:.6g} rad/s ({fm.kind}), |omega| L^2/nu={fm.abs_nd:.6g} (exact "
          f"concentric {exact.abs_nd:.6g}); {args.quantity} on {args.grid}x{args.grid} -> {args.out}")
    if args.png:
        png = args.out.rsplit(".", 1)[0] + ".png"
        _quicklook(g, png, result.outlines(pos, member),
                   f"FE n={fm.n} {member}, e/gap={e:g}, b/a={b:g}: omega L^2/nu = {fm.Omega:.5g} ({fm.kind})")
        print(f"picture -> {png}")
    return 0


def _quicklook(grid, path: str, outlines: dict, title: str) -> None:
    """A picture of a field grid (:class:`solver.fields.Grid`) with the deformed surfaces."""
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np
    from matplotlib.figure import Figure

    from .fields import QUANTITIES

    values = grid.values if np.isrealobj(grid.values) else grid.values.real
    fig = Figure(figsize=(6, 5.2), dpi=100)
    ax = fig.add_subplot()
    lim = np.nanmax(np.abs(values)) or 1.0
    signed = np.nanmin(values) < 0
    mesh = ax.pcolormesh(grid.x * 1e6, grid.y * 1e6, values, shading="auto",
                         cmap="RdBu_r" if signed else "viridis", vmin=-lim if signed else 0, vmax=lim)
    for x, y in outlines.values():
        ax.plot(x * 1e6, y * 1e6, "k", lw=1)
    q = QUANTITIES[grid.quantity]
    fig.colorbar(mesh, ax=ax, label=f"{q.label} [{q.unit or '-'}]")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [um]")
    ax.set_ylabel("y [um]")
    ax.set_aspect("equal")
    fig.savefig(path)


def cmd_stress(args) -> int:
    from pathlib import Path

    from . import stress

    if not 1 <= args.samples <= 100000:
        raise UsageError(f"samples must be between 1 and 100000 (got --samples {args.samples})")
    if not 1 <= args.count <= 10:
        raise UsageError(f"count must be between 1 and 10 (got --count {args.count})")

    def progress(i, total):
        if i % max(1, total // 20) == 0 or i == total:
            print(f"  {i}/{total}", file=sys.stderr, flush=True)

    if args.rereference:
        if not (Path(args.out) / "stress.csv").is_file():
            raise UsageError(f"--rereference needs a stress.csv in --out (no {args.out}/stress.csv)")
        summary = stress.rereference(Path(args.out))
        print(stress.format_summary(summary), end="")
        return 0 if summary["silent_failures"] == 0 else 1
    client = _client(args)
    try:
        if args.reuse:
            try:
                kept = stress.reuse_csv(Path(args.reuse))
            except FileNotFoundError:
                raise UsageError(f"--reuse needs an earlier run's directory with a stress.csv, or its "
                                 f"CSV (.csv, .csv.gz): nothing at {args.reuse}") from None
            if kept.resolve() == (Path(args.out) / "stress.csv").resolve():
                raise UsageError("--reuse and --out must be different runs (the run rewrites --out)")
        _, summary = stress.run(args.samples, args.seed, args.count, Path(args.out), progress, client,
                                reuse=Path(args.reuse) if args.reuse else None)
    finally:
        if client is not None:
            from .cluster import close

            close(client)
    print(stress.format_summary(summary), end="")
    print(f"-> {args.out}/stress.csv, {args.out}/summary.txt")
    return 0 if summary["silent_failures"] == 0 else 1


def cmd_sweep(args) -> int:
    from .sweep import axis_values, follow, sweep_values

    p = parse_sets(args.preset, args.set)
    ns = parse_n(args.n)
    if not 2 <= args.points <= 10000:
        raise UsageError(f"points must be between 2 and 10000 (got --points {args.points})")
    if not 0 <= args.index <= 20:
        raise UsageError(f"index must be between 0 and 20 (got --index {args.index})")
    try:
        values = axis_values(args.lo, args.hi, args.points, not args.linear, "sweep")
    except ValueError as exc:
        raise UsageError(f"{exc}{'' if args.linear else '; --linear for an evenly spaced one'}") from None
    sweep_values(p, args.name, values[:1])  # an unknown quantity fails here, with the known ones
    t0 = time.perf_counter()
    client = _client(args)
    try:
        if client is None:
            curves = {n: follow(p, args.case, args.vessel, n, args.name, values, args.index) for n in ns}
        else:
            futures = {n: client.submit(follow, p, args.case, args.vessel, n, args.name, values, args.index,
                                        pure=False) for n in ns}
            curves = {n: f.result() for n, f in futures.items()}
    finally:
        if client is not None:
            from .cluster import close

            close(client)
    elapsed = time.perf_counter() - t0
    if args.json:
        print(json.dumps({
            "name": args.name, "case": args.case, "vessel": args.vessel, "index": args.index,
            "parameters": p.as_json(), "timing_s": elapsed,
            "curves": {str(n): [{"value": pt.value, "error": pt.error, "certified": pt.certified,
                                 **(pt.mode.as_dict() if pt.mode is not None else {})} for pt in pts]
                       for n, pts in curves.items()}}, indent=1, default=str))
        return 0
    print(f"sweep of {args.name} ({args.case}, {args.vessel} vessel), root {args.index}: |omega| a1^2/nu")
    print(f"{'value':>12}  " + "  ".join(f"{'n=' + str(n):>12}" for n in ns))
    for i, v in enumerate(values):
        cells = []
        for n in ns:
            pt = curves[n][i]
            cells.append(f"{pt.mode.abs_nd:12.6g}" if pt.mode is not None else f"{'-':>12}")
        print(f"{v:12.5g}  " + "  ".join(cells))
    bad = sorted({pt.error for pts in curves.values() for pt in pts if pt.error})
    for message in bad:
        print(f"impossible: {message}")
    print(f"({elapsed:.2f} s)")
    return 0


def parse_axis(text: str, flag: str) -> tuple[str, list[float]]:
    """'gap:1e-6:20e-6:12[:lin]' -> (name, values): log spacing unless ':lin'."""
    from .sweep import axis_values

    parts = text.split(":")
    linear = len(parts) == 5 and parts[4] == "lin"
    if len(parts) not in (4, 5) or (len(parts) == 5 and not linear):
        raise UsageError(f"{flag} must be NAME:FROM:TO:POINTS or NAME:FROM:TO:POINTS:lin (got {text!r})")
    try:
        lo, hi, num = float(parts[1]), float(parts[2]), int(parts[3])
    except ValueError:
        raise UsageError(f"{flag}: FROM and TO must be numbers, POINTS an integer (got {text!r})") from None
    if not 2 <= num <= 200:
        raise UsageError(f"{flag}: POINTS must be between 2 and 200 (got {num})")
    try:
        return parts[0], list(axis_values(lo, hi, num, not linear, "axis"))
    except ValueError as exc:
        raise UsageError(f"{flag}: {exc}{'' if linear else '; add :lin for an evenly spaced one'}") from None


def cmd_map(args) -> int:
    from pathlib import Path

    import numpy as np

    from . import maps

    p = parse_sets(args.preset, args.set)
    (xn, xs), (yn, ys) = parse_axis(args.x, "--x"), parse_axis(args.y, "--y")
    if len(xs) * len(ys) > maps.POINTS_MAX:
        raise UsageError(f"a map has at most {maps.POINTS_MAX} points (asked {len(xs)} x {len(ys)})")
    if not 0 <= args.n <= N_MAX:
        raise UsageError(f"n must be between 0 and {N_MAX} (got --n {args.n})")
    if not 0 <= args.index <= 20:
        raise UsageError(f"index must be between 0 and 20 (got --index {args.index})")
    maps.grid_parameters(p, xn, xs[:1], yn, float(ys[0]))  # unknown or equal names fail here
    t0 = time.perf_counter()
    client = _client(args)
    try:
        if client is None:
            result = maps.parameter_map(p, xn, xs, yn, ys, args.case, args.vessel, args.n, args.index)
        else:  # column 0 first, then the rows in parallel from its roots
            column = client.submit(maps.first_column, p, xn, float(xs[0]), yn, ys, args.case, args.vessel,
                                   args.n, args.index, pure=False).result()
            futures = [client.submit(maps.map_row, p, xn, xs[1:], yn, float(yv), args.case, args.vessel,
                                     args.n, args.index, g, pure=False) for yv, (_, g) in zip(ys, column)]
            rows = [[start, *f.result()] for (start, _), f in zip(column, futures)]
            result = maps.assemble(xn, xs, yn, ys, args.case, args.vessel, args.n, args.index, rows)
    finally:
        if client is not None:
            from .cluster import close

            close(client)
    elapsed = time.perf_counter() - t0
    if args.csv:
        Path(args.csv).write_text(result.to_csv())
    if args.npz:
        np.savez(args.npz, **result.arrays())
    values = result.values(args.quantity)
    if args.json:
        print(json.dumps({"x_name": xn, "y_name": yn, "x": list(xs), "y": list(ys), "case": args.case,
                          "vessel": args.vessel, "n": args.n, "index": args.index, "parameters": p.as_json(),
                          "quantity": args.quantity,
                          "values": [[None if not np.isfinite(v) else v for v in row] for row in values],
                          "errors": {f"{i},{j}": e for (i, j), e in result.errors.items()},
                          "timing_s": elapsed}, indent=1, default=str))
        return 0
    label, unit, _ = maps.QUANTITIES[args.quantity]
    print(f"{label}{f' ({unit})' if unit else ''} of root {args.index}, n = {args.n} "
          f"({args.case}, {args.vessel} vessel): rows {yn}, columns {xn}")
    corner = f"{yn} \\ {xn}"
    print(f"{corner:>14}  " + "  ".join(f"{x:>10.4g}" for x in xs))
    for yv, row in zip(ys, values):
        print(f"{yv:>14.5g}  " + "  ".join(f"{v:>10.4g}" if np.isfinite(v) else f"{'-':>10}" for v in row))
    for message in sorted(set(result.errors.values())):
        print(f"no root: {message}")
    print(f"({elapsed:.2f} s)")
    return 0


def cmd_bench(args) -> int:
    from pathlib import Path

    from . import bench

    _, _, text = bench.run(Path(args.out))
    print(text, end="")
    print(f"-> {args.out}/bench.csv, {args.out}/bench.txt, {args.out}/pareto.png")
    return 0


def cmd_fem(args) -> int:
    try:
        import skfem  # noqa: F401

        from .fem import fem_modes
    except ImportError:
        raise UsageError("the fem command needs scikit-fem: pip install 'microdisk[fem]'") from None
    st, info = configuration(args)
    target = None
    if args.target is not None:
        try:
            target = complex(args.target.replace(" ", ""))
        except ValueError:
            raise UsageError(f"target must be a complex number such as 1.5 or 0.04j "
                             f"(got --target {args.target})") from None
    result = fem_modes(st, count=args.count, target=target, refine=args.refine,
                       eccentricity=args.eccentricity, ellipticity=args.ellipticity, n_hint=args.n_hint)
    if args.json:
        out = {**info, "timing_s": result.timing_s, "dof": result.dof, "elements": result.elements,
               "eccentricity": result.eccentricity, "ellipticity": result.ellipticity,
               "refine": result.refine, "target": None if target is None else [target.real, target.imag],
               "certified": False, "notes": [],
               "modes": [{**m.as_dict(), "dof": result.dof, "timing_s": result.timing_s}
                         for m in result.modes]}
        print(json.dumps(out, indent=1))
        return 0
    where = (f"stack={st.name}" if "stack" in info
             else f"case={args.case} vessel={args.vessel} preset={args.preset}")
    print(f"{where}  e/gap={args.eccentricity:g} b/a={args.ellipticity:g}  FEM P2/P1, "
          f"{result.elements} triangles, {result.dof} dof")
    print(f"{'n':>3} {'#':>2} {'Re Omega':>14} {'Im Omega':>14} {'|Omega|':>12} {'f (Hz)':>11} "
          f"{'kind':>11} {'purity':>7} {'mult':>4}")
    for m in result.modes:
        print(f"{m.n:3d} {m.index:2d} {m.Omega.real:14.8g} {m.Omega.imag:14.8g} {m.abs_nd:12.7g} "
              f"{m.frequency_hz:11.4g} {m.kind:>11} {m.n_purity:7.4f} {m.multiplicity:4d}")
    print(f"{len(result.modes)} modes in {result.timing_s:.3f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "modes":
            return cmd_modes(args)
        if args.command == "field":
            return cmd_field(args)
        if args.command == "stress":
            return cmd_stress(args)
        if args.command == "sweep":
            return cmd_sweep(args)
        if args.command == "map":
            return cmd_map(args)
        if args.command == "bench":
            return cmd_bench(args)
        if args.command == "fem":
            return cmd_fem(args)
        return cmd_table2(args)
    except (UsageError, ParameterError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

