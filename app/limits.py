"""What one request may ask of the server (a URL or widget value beyond a limit is clamped and the
status area says so).  Set at start-up: ``python -m app --max-n 60 --time-limit 60 ...``."""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class Limits:
    """Per-request limits of the explorer.  The defaults keep a 2-core server responsive for a
    classroom: the solver is validated up to n = 30 by the stress test, and checked against mpmath to
    n = 80 (``solver.params.N_MAX``, the most a server may allow)."""

    n_max: int = 40                # largest circumferential number n (spectrum range and selection)
    count_max: int = 6             # roots per n
    index_max: int = 9             # selected root index (0 = lowest)
    sweep_points_max: int = 200    # points of one sweep
    map_points_max: int = 900      # points of one map of two parameters (rows x columns)
    field_grid_max: int = 320      # field grid (px per side)
    time_limit_s: float = 30.0     # one computation (one n, one field, one sweep point, one 3-D frame)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not v > 0 and not (f.name in ("n_max", "index_max") and v == 0):
                raise ValueError(f"limit {f.name} must be positive (got {v!r})")
        from solver.params import N_MAX

        if self.n_max > N_MAX:
            raise ValueError(f"limit n_max must be at most {N_MAX}, the solver's verified range "
                             f"(got {self.n_max})")
        if self.count_max > 20:
            raise ValueError(f"limit count_max must be at most 20 (got {self.count_max})")

    @staticmethod
    def flag(name: str) -> str:
        """The command-line flag that sets limit ``name`` (e.g. n_max -> --max-n)."""
        return {"n_max": "--max-n", "count_max": "--max-count", "index_max": "--max-index",
                "sweep_points_max": "--max-sweep-points", "map_points_max": "--max-map-points",
                "field_grid_max": "--max-grid",
                "time_limit_s": "--time-limit"}[name]

    def clamp(self, name: str, value: int | float, what: str) -> tuple[int | float, str | None]:
        """``value`` clamped to limit ``name``, with the message for the status area (or None)."""
        hi = getattr(self, name)
        if value <= hi:
            return value, None
        return hi, (f"{what} = {value:g} is above this server's limit of {hi:g}; using {hi:g} "
                    f"(the server's {self.flag(name)} option raises it)")


DEFAULT = Limits()
