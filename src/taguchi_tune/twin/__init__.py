"""A calibrated twin of a user's axis, identified from the traces the backends log (docs/twin.md).

- :mod:`~taguchi_tune.twin.laws`: the controller laws as the backends apply the gains;
- :mod:`~taguchi_tune.twin.model`: the generic model family of the axis;
- :mod:`~taguchi_tune.twin._kernel` and :mod:`~taguchi_tune.twin.simulate`: the compiled,
  batched closed loop;
- :mod:`~taguchi_tune.twin.traces`: what the twin reads from a store;
- :mod:`~taguchi_tune.twin.fit`: least squares and the fit's quality on held-out moves;
- :mod:`~taguchi_tune.twin.twin`: the fitted twin (``simulate``, ``sweep``);
- :mod:`~taguchi_tune.twin.figure`: measured against twin traces.
"""

from taguchi_tune.twin.fit import fit_traces, fit_twin
from taguchi_tune.twin.laws import LAWS, Law, apply_law
from taguchi_tune.twin.model import MODES, PARAMS, TwinModel
from taguchi_tune.twin.traces import AxisTraces, read_traces
from taguchi_tune.twin.twin import FitQuality, SweepResult, Twin, TwinRun

__all__ = ["LAWS", "MODES", "PARAMS", "AxisTraces", "FitQuality", "Law", "SweepResult", "Twin",
           "TwinModel", "TwinRun", "apply_law", "fit_traces", "fit_twin", "read_traces"]
