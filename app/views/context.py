"""What a view is given: the frozen context it draws, and the services it may use.

A view never holds the explorer.  The controller (:class:`app.session.Explorer`) hands each view
a :class:`ModeContext` of the selected mode, frozen when the request was made, and one
:class:`Services` at construction: the session's jobs, the compute engine, the server's limits,
the status area, the state, and a way to ask for the visible view to be refreshed."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from solver.modes import Mode
from solver.params import Parameters


class ModeContext(NamedTuple):
    """The selected mode and what it was solved for (immutable: a job keeps the one it was made for)."""

    params: Parameters
    case: str          # the configuration: a paper case or a stack (app.configs)
    vessel: str
    mode: Mode
    units: str         # the frequency unit shown ('nondim', 'Hz', 'rad/s')

    def selection(self) -> tuple:
        """What a result made for this context depends on: parameters, configuration and root (not
        the units, nor the root's refinement in the background)."""
        return self.params, self.case, self.vessel, self.mode.n, self.mode.index


@dataclass(frozen=True)
class Services:
    """What a view may use of its session."""

    jobs: Any          # app.jobs.SessionJobs: run / apply / cancel / current / running
    engine: Any        # app.engine.Engine: compute / cached
    limits: Any        # app.limits.Limits
    status: Any        # app.views.readout.StatusView: set(key, message, level)
    state: Any         # app.state.ExplorerState
    refresh: Callable[[], None]   # recompute the visible view (one of its own controls changed)
