"""Roots table with CSV / JSON downloads."""

from __future__ import annotations

import io
import json

import pandas as pd
import panel as pn
from bokeh.models import ScientificFormatter

from solver.modes import ModeSet
from solver.params import Parameters

from ..configs import description

COLUMNS = [
    "n",
    "index",
    "kind",
    "abs_nd",
    "omega_nd_re",
    "omega_nd_im",
    "omega_re",
    "omega_im",
    "frequency_hz",
    "damping_ratio",
    "certified",
    "error_estimate",
]


def _scientific(digits: int) -> ScientificFormatter:
    """Plain decimals from 1e-4 to 1e4 (``digits`` after the point), powers of ten outside (``digits``
    after the mantissa's point)."""
    return ScientificFormatter(precision=digits, power_limit_low=-4, power_limit_high=4)


#: digits shown of the float columns: nondimensional roots 10, the dimensional ones and the damping
#: ratio 6, the error bound its order of magnitude (the CSV and JSON have every digit)
DIGITS = {**dict.fromkeys(("abs_nd", "omega_nd_re", "omega_nd_im"), 10),
          **dict.fromkeys(("omega_re", "omega_im", "frequency_hz", "damping_ratio"), 6),
          "error_estimate": 1}
#: column widths (px) that fit the formatted values; the table scrolls sideways in a narrow window
WIDTHS = {"n": 40, "index": 50, "kind": 95, "certified": 75, "error_estimate": 105,
          **{c: 145 if d == 10 else 115 for c, d in DIGITS.items() if c != "error_estimate"}}


class RootsView:
    def __init__(self) -> None:
        self._records: list[dict] = []
        self._meta: dict = {}
        self.stale = False  # the table is refreshed when its tab is shown
        # Bokeh's DataTable (its script is on every page anyway), not Tabulator: Tabulator's
        # 0.54 MB of script and style sheet would load with every page for a tab few open
        self.table = pn.widgets.DataFrame(
            pd.DataFrame(columns=COLUMNS),
            disabled=True,
            show_index=False,
            height=300,
            sizing_mode="stretch_width",
            autosize_mode="none",     # "fit_columns" fails in BokehJS 3.x (bokeh#14204: row is not defined)
            widths=WIDTHS,
            reorderable=False,   # needs jquery-ui, which the page does not load
            formatters={c: _scientific(d) for c, d in DIGITS.items()},   # Bokeh models: one set per page
            css_classes=["md-roots-table"],
        )
        self.csv = pn.widgets.FileDownload(
            callback=self._csv,
            filename="microdisk-roots.csv",
            label="Download CSV",
            button_type="primary",
            width=160,
        )
        self.json = pn.widgets.FileDownload(
            callback=self._json,
            filename="microdisk-roots.json",
            label="Download JSON",
            button_type="primary",
            width=160,
        )
        self.panel = pn.Column(
            pn.Row(self.csv, self.json), self.table, sizing_mode="stretch_width", css_classes=["md-roots"]
        )

    def update(self, params: Parameters, case: str, vessel: str, main: dict[int, ModeSet]) -> None:
        self.stale = False
        self._records = [m.as_dict() for ms in main.values() for m in ms.modes]
        certified = all(ms.certified for ms in main.values())
        self._meta = {**description(params, case, vessel), "certified": certified}
        df = pd.DataFrame(self._records, columns=list(self._records[0]) if self._records else COLUMNS)
        self.table.value = df[[c for c in COLUMNS if c in df.columns]]

    def _csv(self) -> io.StringIO:
        buf = io.StringIO()
        pd.DataFrame(self._records).to_csv(buf, index=False)
        buf.seek(0)
        return buf

    def _json(self) -> io.StringIO:
        return io.StringIO(json.dumps({**self._meta, "modes": self._records}, indent=1))
