"""The paper's Table 2 (El Baroudi & Razafimahery), all 33 entries, +-1e-3 absolute.

The printed values are truncated or rounded to three decimals.  Entry both/n=3 is a known
misprint (printed 0.238, exact 0.2354): asserted as an expected deviation, not skipped.
"""

import json
from pathlib import Path

import pytest

from solver.modes import find_modes
from solver.params import PAPER
from solver.reference import TABLE2, TABLE2_MISPRINTS, TABLE2_TOLERANCE

ENTRIES = [(case, n, v) for case, d in TABLE2.items() for n, v in d.items()]


@pytest.mark.parametrize(("case", "n", "printed"), ENTRIES, ids=[f"{c}-n{n}" for c, n, _ in ENTRIES])
def test_table2_entry(case, n, printed):
    ms = find_modes(PAPER, case, "rigid", n, 1, high_precision=False)
    assert ms.certified, ms.notes
    mode = ms.modes[0]
    if (case, n) in TABLE2_MISPRINTS:
        assert abs(mode.abs_nd - 0.2354) < 1e-4
        assert abs(mode.abs_nd - printed) > TABLE2_TOLERANCE   # the misprint stays visible
    else:
        assert abs(mode.abs_nd - printed) <= TABLE2_TOLERANCE
    if case == "vacuum":
        assert mode.kind == "undamped" and mode.Omega.imag == 0
    else:
        # the paper's fluid roots are purely imaginary: overdamped relaxation
        assert mode.kind == "overdamped" and mode.Omega.real == 0 and mode.Omega.imag > 0


def test_embedded_table_matches_shared_reference():
    path = Path(__file__).resolve().parents[2] / "shared" / "reference" / "table2.json"
    if not path.exists():
        pytest.skip("shared/reference not beside the checkout")
    data = json.loads(path.read_text())
    for case, entries in TABLE2.items():
        assert {int(k): v for k, v in data[case].items()} == entries


def test_first_vacuum_roots_to_more_digits():
    """With E1 = 2 MPa (plane strain) the vacuum column comes out to every printed digit."""
    assert find_modes(PAPER, "vacuum", "rigid", 2, 1).modes[0].abs_nd == pytest.approx(1.55707, abs=5e-6)
    assert find_modes(PAPER, "vacuum", "rigid", 0, 1).modes[0].abs_nd == pytest.approx(21.24064, abs=5e-5)


def test_complex_pair_n1_both():
    """Beyond the lowest root: an oscillatory pair omega a1^2/nu = +-8.008 + 5.132j (n = 1)."""
    ms = find_modes(PAPER, "both", "rigid", 1, 3, high_precision=False)
    osc = [m for m in ms.modes if m.kind == "oscillatory"]
    assert osc and osc[0].Omega == pytest.approx(8.008 + 5.132j, abs=2e-3)
    assert 0 < osc[0].damping_ratio < 1
