"""The command line contract: JSON fields, --n syntax, exit status 2 with one line on bad input."""

import json
import subprocess
import sys

import pytest

from solver.__main__ import main, parse_n


def run(*args):
    proc = subprocess.run([sys.executable, "-m", "solver", *args], capture_output=True, text=True,
                          timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


def test_json_of_incompressible_fluids_is_strict_json():
    """c = inf (incompressible) was written as the bare word Infinity, which strict JSON readers
    (JavaScript's JSON.parse, jq) refuse; it is "inf", as a stack's layers write it."""
    code, out, _ = run("modes", "--n", "2", "--count", "1", "--set", "c1=inf", "--set", "c2=inf", "--json")
    assert code == 0

    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")
    data = json.loads(out, parse_constant=refuse)
    assert data["parameters"]["c1"] == data["parameters"]["c2"] == "inf"
    assert data["parameters"]["eta2"] == 0.01


def test_modes_json_contract():
    code, out, _ = run("modes", "--case", "both", "--vessel", "rigid", "--n", "2,3", "--count", "2",
                       "--set", "eta2=0.01", "--json")
    assert code == 0
    data = json.loads(out)
    assert set(data) >= {"parameters", "case", "vessel", "timing_s", "modes"}
    assert set(data["parameters"]) >= {"a1", "a2", "a3", "a4", "rho_f1", "rho_f2", "eta1", "eta2", "c1", "c2",
                                       "rho_s1", "rho_s2", "E1", "E2", "poisson1", "poisson2"}
    modes = data["modes"]
    assert [(m["n"], m["index"]) for m in modes] == [(2, 0), (2, 1), (3, 0), (3, 1)]
    keys = {"n", "index", "omega_re", "omega_im", "omega_nd_re", "omega_nd_im", "abs_nd", "kind",
            "damping_ratio", "residual", "certified"}
    assert all(keys <= set(m) for m in modes)
    assert modes[0]["abs_nd"] == pytest.approx(0.0406665, abs=1e-6)
    assert modes[0]["kind"] == "overdamped" and modes[0]["certified"]
    # omega in rad/s is omega_nd * nu / a1^2
    p = data["parameters"]
    scale = (p["eta2"] / p["rho_f2"]) / p["a1"] ** 2
    assert modes[0]["omega_im"] == pytest.approx(modes[0]["omega_nd_im"] * scale, rel=1e-12)


def test_tolerance_decides_the_mpmath_polish():
    """Both fluids, elastic vessel, n = 2: the double-precision estimates of these roots are
    ~1e-12 (the vessel's transfer basis; ~1e-10 with its Bessel basis), above a tolerance of
    1e-14, so they are polished in mpmath; a plot's 1e-6 needs none, and the roots agree to the
    estimate."""
    base = ["modes", "--case", "both", "--vessel", "elastic", "--n", "2", "--count", "2", "--json"]
    code, out, _ = run(*base, "--tol", "1e-14")
    strict = json.loads(out)["modes"]
    code2, out2, _ = run(*base, "--tol", "1e-6")
    loose = json.loads(out2)["modes"]
    assert code == code2 == 0
    assert any(m["precision"].startswith("mp") for m in strict)
    assert all(m["precision"] == "double" for m in loose)
    for a, b in zip(strict, loose):
        za = complex(a["omega_nd_re"], a["omega_nd_im"])
        zb = complex(b["omega_nd_re"], b["omega_nd_im"])
        assert abs(za - zb) <= b["error_estimate"] * b["abs_nd"]
        assert b["error_estimate"] <= 1e-6
        if a["precision"].startswith("mp"):
            assert a["omega_nd_digits"]


def test_n_syntax():
    assert parse_n("2") == [2]
    assert parse_n("0-3") == [0, 1, 2, 3]
    assert parse_n("1,3,5") == [1, 3, 5]


@pytest.mark.parametrize(("args", "needle"), [
    (["modes", "--set", "a2=4e-6"], "a2 must be greater than a1"),
    (["modes", "--set", "E1=-3"], "E1 must be positive"),
    (["modes", "--set", "poisson1=0.7"], "poisson1 must lie in (-1, 0.5)"),
    (["modes", "--set", "eta2=abc"], "eta2 must be a number"),
    (["modes", "--set", "E1=nan"], "E1 must be a number"),
    (["modes", "--set", "foo=1"], "unknown parameter 'foo'"),
    (["modes", "--n", "-2"], "n must be"),
    (["modes", "--n", "x"], "n must be"),
    (["modes", "--case", "inside"], "case"),
    (["modes", "--preset", "honey"], "preset must be one of"),
    (["modes", "--count", "0"], "count must be"),
    (["modes", "--n", "81"], "n must be at most 80"),
    (["modes", "--tol", "0.5"], "tol must be between"),
    (["modes", "--precision", "500"], "precision must be between"),
    (["bogus"], "invalid choice"),
])
def test_bad_input_exit_2_one_line(args, needle, capsys):
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_table2_command():
    code, out, _ = run("table2", "--json")
    assert code == 0
    rows = json.loads(out)["rows"]
    assert len(rows) == 33
    bad = [r for r in rows if not r["within_tolerance"]]
    assert [(r["case"], r["n"]) for r in bad] == [("both", 3)] and "misprint" in bad[0]["note"]
