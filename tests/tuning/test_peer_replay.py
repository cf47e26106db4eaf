"""The peers' incremental replay (docs/campaigns.md, "Strategies"): what a strategy keeps from
one proposal to the next changes no proposal, bit for bit, and the history's scoring with a
moving trip penalty matches a hand computation."""

import math

import numpy as np
import pytest
from strategy_conformance import canon

from taguchi_tune.control.factors import Factor
from taguchi_tune.tuning import _search, peers
from taguchi_tune.tuning._search import evaluations
from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    History,
    Measured,
    Measurement,
    StudySpec,
)
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.windows import Window

FACTORS = (Factor("KP", integer=True, lower=1, upper=2000),
           Factor("KF", integer=False, lower=0.0, upper=10.0, resolution=0.01))
SPEC = StudySpec("toy", "toy/X", ("X", "Y"), FACTORS, "feedrate", (1.0, 2.0), "axis")
WINDOWS = {(a, f.name): Window.of(f, levels) for a in ("X", "Y")
           for f, levels in zip(FACTORS, ([40, 70, 100], [1.0, 2.0, 3.0]), strict=True)}



PEERS = [("random", {}), ("nelder-mead", {}), ("optuna", {"sampler": "tpe"}),
         ("optuna", {"sampler": "cmaes"}), ("gp", {})]


def response(kp, kf, f):
    # A bowl at KP 800, KF 6.5 whose worst responses grow with KP (so the trip penalty, ten
    # times the worst response so far, moves as the search goes), tripping above KP 940 or
    # KF 4.5, which every search from KP 900, KF 2 runs into.
    if kp > 940 or kf > 4.5:
        return math.nan
    return 0.01 + ((kp - 800) / 400) ** 2 + ((kf - 6.5) / 5) ** 2 + 0.001 * f


def measure(batch):
    y = {a: np.array([[response(c.gains[a]["KP"], c.gains[a]["KF"], f) for f in (1.0, 2.0)]
                      for c in batch.candidates]) for a in SPEC.axes}
    return Measured(batch, y, tripped=int(sum(np.isnan(v).sum() for v in y.values())))


def drive(name, options, budget=40):
    strategy = build_strategy(name, StudyContext(WINDOWS, {"options": options | {
        "budget": budget}}, "toy", seed=4))
    start = {a: {"KP": 900.0, "KF": 2.0} for a in SPEC.axes}
    history = History(SPEC, SPEC.measurement(start, {a: [response(900, 2, f) for f in (1, 2)]
                                                     for a in SPEC.axes}))
    said = []
    while True:
        proposal = strategy.propose(history)
        said.append(canon(proposal))
        if not hasattr(proposal.next, "candidates"):
            break
        history = history.then(measure(proposal.next))
    return history, said, canon(strategy.result(history))


@pytest.mark.parametrize(("name", "options"), PEERS)
def test_the_replay_cache_changes_no_proposal(name, options, monkeypatch):
    monkeypatch.setattr(_search, "MEMOISE", False)
    history, plain, plain_result = drive(name, options)
    assert any(m.tripped for m in history.batches), "the toy never tripped: no moving penalty"
    monkeypatch.setattr(_search, "MEMOISE", True)
    _search._MEMO.clear()
    peers._KEYS.clear()
    _, kept, kept_result = drive(name, options)
    assert kept == plain
    assert kept_result == plain_result


def _batch(t, gains):
    return Batch("trial", f"trial {t}", f"toy/t{t}",
                 tuple(Candidate({a: dict(g) for a in SPEC.axes}, "") for g in gains))


def _smaller(y):
    # The smaller-the-better S/N, written out: -10 log10 of the mean square.
    return -10.0 * math.log10(sum(v * v for v in y) / len(y))


def test_the_scoring_follows_the_moving_penalty():
    start = {a: {"KP": 10.0, "KF": 1.0} for a in SPEC.axes}
    h0 = History(SPEC, SPEC.measurement(start, {"X": [1.0, 2.0], "Y": [1.0, 1.0]}))
    b1 = Measured(_batch(1, [{"KP": 20.0, "KF": 1.0}]),
                  {"X": np.array([[3.0, np.nan]]), "Y": np.array([[1.0, 1.0]])}, tripped=1)
    b2 = Measured(_batch(2, [{"KP": 30.0, "KF": 1.0}, {"KP": 40.0, "KF": 1.0}]),
                  {"X": np.array([[5.0, 4.0], [np.nan, np.nan]]),
                   "Y": np.array([[2.0, 2.0], [0.5, 0.5]])}, tripped=2)
    h1, h2 = h0.then(b1), h0.then(b1).then(b2)
    _search._MEMO.clear()
    first = evaluations(h1)  # the penalty is 10 x 3 on X
    assert [e.value for e in first] == pytest.approx([
        (_smaller([1, 2]) + _smaller([1, 1])) / 2,
        (_smaller([3, 30]) + _smaller([1, 1])) / 2])
    second = evaluations(h2)  # the worst X is now 5: every trip of X counts as 50
    expected = [(_smaller([1, 2]) + _smaller([1, 1])) / 2,
                (_smaller([3, 50]) + _smaller([1, 1])) / 2,
                (_smaller([5, 4]) + _smaller([2, 2])) / 2,
                (_smaller([50, 50]) + _smaller([0.5, 0.5])) / 2]
    assert [e.value for e in second] == pytest.approx(expected)
    assert [(e.batch, e.row, e.complete) for e in second] == [
        (-1, 0, True), (0, 0, False), (1, 0, True), (1, 1, False)]
    # The shorter history again (not an extension of the last one), and the same histories
    # rebuilt from new objects (what a resumed campaign reads from the store): the same bits.
    assert [e.value for e in evaluations(h1)] == [e.value for e in first]
    copy = History(SPEC, SPEC.measurement(start, {"X": [1.0, 2.0], "Y": [1.0, 1.0]}),
                   tuple(Measured(m.batch, {a: m.y[a].copy() for a in SPEC.axes}, m.tripped)
                         for m in h2.batches))
    assert [e.value for e in evaluations(copy)] == [e.value for e in second]


def test_nothing_measured_yet_scores_against_ones():
    # Every axis tripped everywhere: the penalty is scaled to a reference of ones (10).
    nan = (math.nan, math.nan)
    start = Measurement({a: {"KP": 10.0, "KF": 1.0} for a in SPEC.axes}, {"X": nan, "Y": nan},
                        {"X": -math.inf, "Y": -math.inf}, penalised=2)
    _search._MEMO.clear()
    (only,) = evaluations(History(SPEC, start))
    assert only.value == pytest.approx(_smaller([10, 10])) and not only.complete


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
@pytest.mark.parametrize(("n", "d"), [(30, 4), (90, 32)])
def test_the_gp_likelihood_is_scikit_learns_bit_for_bit(n, d):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    rng = np.random.default_rng(n + d)
    x = rng.random((n, d))
    y = np.sin(x @ rng.normal(size=d)) + 0.05 * rng.normal(size=n)

    def kernel():
        return ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
            length_scale=np.full(d, 0.2), length_scale_bounds=(1e-3, 10.0),
            nu=2.5) + WhiteKernel(1e-2, (1e-6, 1.0))

    options = {"normalize_y": True, "n_restarts_optimizer": 1, "random_state": 3}
    stock = GaussianProcessRegressor(kernel(), **options).fit(x, y)
    short = peers._regressor(kernel(), **options).fit(x, y)
    assert short.kernel_.theta.tobytes() == stock.kernel_.theta.tobytes()
    assert short.log_marginal_likelihood_value_ == stock.log_marginal_likelihood_value_
    for theta in rng.uniform(stock.kernel_.bounds[:, 0], stock.kernel_.bounds[:, 1], (3, d + 2)):
        value, gradient = short.log_marginal_likelihood(theta, eval_gradient=True)
        ref_value, ref_gradient = stock.log_marginal_likelihood(theta, eval_gradient=True)
        assert value == ref_value and gradient.tobytes() == ref_gradient.tobytes()
