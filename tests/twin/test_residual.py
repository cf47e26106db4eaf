"""The twin's residual: what its family does not model, measured at one gain set and carried to
the others (docs/twin.md §4, "The residual").

The "machine" is the twin's kernel on ``twin_stores.TRUE_MODEL`` plus a disturbance the
family does not have (a speed that varies along the stroke, as friction varying along the
travel does on a velocity-mode drive). The twin is given the true model, so what is checked is
the residual alone: at the anchor gains the twin reproduces the machine's following error
exactly; at other gains the disturbance recovered by deconvolution predicts the machine's
error through the loop, where adding the residual as measured (or leaving it out) does not.
The kernel's two new inputs are checked against closed forms: a constant speed disturbance on
a proportional loop at rest leaves the error ``−d / (gain · Pgain)``, and a residual adds to
the following error the metrics are computed from.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from twin_stores import TRUE_MODEL, strokes, write_store

from taguchi_tune.errors import InputError
from taguchi_tune.twin import Twin, fit_twin
from taguchi_tune.twin.laws import Law
from taguchi_tune.twin.model import TwinModel
from taguchi_tune.twin.simulate import Stroke, run_lanes
from taguchi_tune.twin.traces import Move

PID = Law("linuxcnc_pid")
ANCHOR = {"Pgain": 25.0, "FF1": 0.9}


def _disturbance(stroke: Stroke) -> np.ndarray:
    """A speed (mm/s) the family does not model: 0.6 mm/s at 3 Hz and 0.25 mm/s at 11 Hz."""
    t = np.arange(stroke.command.size) * stroke.ts_s
    return 0.6 * np.sin(2 * np.pi * 3.0 * t) + 0.25 * np.cos(2 * np.pi * 11.0 * t + 0.4)


def _machine(gains: dict[str, float]) -> list[Move]:
    """The machine's moves at ``gains``, one per feedrate (traces as the backend logs them)."""
    sk = strokes()
    res = run_lanes(PID, [gains] * len(sk), TRUE_MODEL, sk, list(range(len(sk))), align=1,
                    traces=True, disturbance=[_disturbance(s) for s in sk])
    assert res.feedback is not None and res.output is not None
    return [Move(f"m/{gains['Pgain']}/{j}", "done", dict(gains), dict(s.noise),
                 s.command.copy(), res.feedback[j, : s.command.size].copy(),
                 res.output[j, : s.command.size].copy()) for j, s in enumerate(sk)]


@pytest.fixture(scope="module")
def twin(tmp_path_factory: pytest.TempPathFactory) -> Twin:
    store = write_store(tmp_path_factory.mktemp("residual") / "x.sqlite")
    # The true model: what is tested is the residual, not the fit.
    return replace(fit_twin(store), model=TRUE_MODEL)


def _error(moves: list[Move]) -> list[np.ndarray]:
    return [m.command - m.feedback for m in moves]


def test_a_constant_speed_disturbance_leaves_the_proportional_error() -> None:
    model = TwinModel(gain=0.95, tau1=0.01)
    s = Stroke({"feedrate": 0.0}, np.zeros(3000), 0.0, 1e-3, 50)
    d = 0.4  # mm/s, pushing the axis forward
    res = run_lanes(PID, [{"Pgain": 20.0}], model, [s], [0], align=1, traces=True,
                    disturbance=[np.full(3000, d)])
    assert res.feedback is not None
    e = -res.feedback[0]
    assert e[-1] == pytest.approx(-d / (0.95 * 20.0), rel=1e-6)


def test_a_residual_adds_to_the_error_the_metrics_see() -> None:
    s = strokes()[1]
    plain = run_lanes(PID, [ANCHOR], TRUE_MODEL, [s], [0], align=1, traces=True)
    zero = run_lanes(PID, [ANCHOR], TRUE_MODEL, [s], [0], align=1, traces=True,
                     residual=[np.zeros(s.command.size)], disturbance=[None])
    for a, b in ((plain.y, zero.y), (plain.max_following_error, zero.max_following_error)):
        assert np.array_equal(a, b)  # a zero residual changes nothing, bit for bit
    r = 0.05 * np.sin(np.linspace(0.0, 40.0, s.command.size))
    added = run_lanes(PID, [ANCHOR], TRUE_MODEL, [s], [0], align=1, traces=True, residual=[r])
    assert plain.feedback is not None and added.feedback is not None
    e_plain = s.command - plain.feedback[0]
    e_added = s.command - added.feedback[0]
    np.testing.assert_allclose(e_added, e_plain + r, atol=1e-12)
    assert added.max_following_error[0] == pytest.approx(float(np.max(np.abs(e_plain + r))))
    with pytest.raises(InputError, match="residual of stroke 0 is not finite"):
        run_lanes(PID, [ANCHOR], TRUE_MODEL, [s], [0], align=1,
                  residual=[np.full(s.command.size, np.nan)])


def test_at_the_anchor_the_twin_is_the_machine(twin: Twin) -> None:
    moves = _machine(ANCHOR)
    done = twin.with_residual(moves, ANCHOR)
    runs = done.simulate(ANCHOR)
    assert isinstance(runs, list)
    # The residual is measured with the model run from where each anchor move started (its
    # first logged feedback); the twin's runs start at rest on the command, as these moves
    # did. A backend that logs the feedback after the law (align 1, as here) logs the first
    # one a period late: the two starts differ by that period's motion (a nanometre here).
    for run, e in zip(runs, _error(moves), strict=True):
        np.testing.assert_allclose(run.command - run.feedback, e, atol=1e-5)
    with pytest.raises(InputError, match="no finished move at gains"):
        twin.with_residual(moves, {"Pgain": 30.0, "FF1": 0.9})


@pytest.mark.parametrize("gains", [{"Pgain": 15.0, "FF1": 1.0}, {"Pgain": 40.0, "FF1": 0.8}])
def test_the_disturbance_carries_to_other_gains_through_the_loop(
        twin: Twin, gains: dict[str, float]) -> None:
    moves = _machine(ANCHOR)
    truth = _error(_machine(gains))
    variants = {"model alone": twin, "as measured": twin.with_residual(
        moves, ANCHOR, through_loop=False), "through the loop": twin.with_residual(moves, ANCHOR)}
    worst = {}
    for name, t in variants.items():
        runs = t.simulate(gains)
        assert isinstance(runs, list)
        worst[name] = max(float(np.sqrt(np.mean((r.command - r.feedback - e) ** 2))
                                / np.sqrt(np.mean(e ** 2))) for r, e in zip(runs, truth,
                                                                            strict=True))
    # The true model and a linear disturbance: the deconvolution recovers it (a per cent of
    # the error is the regularisation and the dead band); the other two miss by its size.
    assert worst["through the loop"] < 0.01, worst
    assert worst["as measured"] > 5 * worst["through the loop"], worst
    assert worst["model alone"] > 5 * worst["through the loop"], worst


def test_carried_both_ways_the_sweep_takes_the_worse(twin: Twin) -> None:
    moves = _machine(ANCHOR)
    sets = [{"Pgain": p, "FF1": f} for p in (12.0, 25.0, 45.0) for f in (0.7, 1.0)]
    loop = twin.with_residual(moves, ANCHOR, carry="loop").sweep(sets)
    measured = twin.with_residual(moves, ANCHOR, carry="measured").sweep(sets)
    both = twin.with_residual(moves, ANCHOR, carry="both").sweep(sets)
    # The worse index at every noise level, so an S/N at most the worse of the two.
    np.testing.assert_array_equal(both.y, np.maximum(loop.y, measured.y))
    assert np.all(both.sn <= np.minimum(loop.sn, measured.sn) + 1e-12)
    assert not np.array_equal(loop.sn, measured.sn)  # the two hypotheses do differ
    with pytest.raises(InputError, match="carry must be loop, measured or both"):
        twin.with_residual(moves, ANCHOR, carry="sideways")
