"""A study's traces as the twin strategy reads them (``twin.traces.history_traces``).

LinuxCNC logs no 50 ms time trace ``t``: the servo period then comes from the experiment's
metrics (motion time over the periods logged), which the campaign loop's trace source adds as
``servo_period_s`` (docs/campaigns.md, "The twin strategy"). Without either the twin says so
in one line, and the strategy falls back to the Taguchi rule with that reason.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest
from test_strategy import Machine, _spec, _start

from taguchi_tune.errors import InputError
from taguchi_tune.tuning.base import History
from taguchi_tune.twin.traces import history_traces


def _without_t(history: History, period: float | None) -> History:
    """The same history whose traces look like LinuxCNC's: no ``t``, and the period from the
    metrics when ``period`` is given."""
    source = history.traces

    def traces(key: str) -> Mapping[str, np.ndarray] | None:
        logged = source(key)
        if logged is None:
            return None
        out = {k: v for k, v in logged.items() if k != "t"}
        if period is not None:
            out["servo_period_s"] = np.array([period])
        return out

    return History(history.spec, history.start, history.batches, history.start_keys, traces)


def test_the_servo_period_comes_from_the_metrics_without_a_time_trace() -> None:
    history = _start(_spec(), Machine())
    with_t = history_traces(history)
    linuxcnc = history_traces(_without_t(history, 1e-3))
    assert linuxcnc.ts_s == pytest.approx(1e-3) and with_t.ts_s == pytest.approx(1e-3)
    assert linuxcnc.log_every == with_t.log_every == 50  # the 50 ms log over 1 ms periods
    assert [m.key for m in linuxcnc.moves] == [m.key for m in with_t.moves]


def test_no_period_at_all_is_one_line() -> None:
    history = _without_t(_start(_spec(), Machine()), None)
    with pytest.raises(InputError, match="no finished experiment with a 50 ms log") as err:
        history_traces(history)
    assert "\n" not in str(err.value)
