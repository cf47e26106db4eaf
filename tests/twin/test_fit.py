"""The twin's fit: it finds the parameters of an axis of its own family again (docs/twin.md §4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from twin_stores import FEEDRATES, TRUE_MODEL, write_store

from taguchi_tune.errors import InputError
from taguchi_tune.twin import Twin, fit_twin, read_traces
from taguchi_tune.twin.fit import nrmse
from taguchi_tune.twin.model import TwinModel


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_store(tmp_path_factory.mktemp("twin") / "x.sqlite")


@pytest.fixture(scope="module")
def twin(store: Path) -> Twin:
    return fit_twin(store)


def test_fit_recovers_the_parameters_of_its_own_simulation(twin: Twin) -> None:
    assert twin.ok, twin.quality.reason
    m = twin.model
    # With sensor noise of 0.2 um on following errors of 0.1-1 mm: the gain, the main lag and
    # the dead band within a few per mille to per cent; the second lag (2 ms) and the delay
    # (0.3 ms) trade a little against each other.
    assert m.gain == pytest.approx(TRUE_MODEL.gain, rel=0.005)
    assert m.tau1 == pytest.approx(TRUE_MODEL.tau1, rel=0.03)
    assert m.deadband == pytest.approx(TRUE_MODEL.deadband, rel=0.03)
    assert m.offset == pytest.approx(TRUE_MODEL.offset, abs=0.003)
    assert m.tau2 == pytest.approx(TRUE_MODEL.tau2, abs=3e-4)
    assert m.delay == pytest.approx(TRUE_MODEL.delay, abs=0.1)
    assert twin.quality.nrmse_median < 0.01
    assert twin.quality.law_check is not None and twin.quality.law_check < 1e-9
    held = twin.quality.held_out
    assert {m.noise["feedrate"] for m in held} == set(FEEDRATES)  # every level held out
    assert len(held) == 9 and not any(m.in_fit for m in held)


def test_a_discrete_drive_with_its_droop_after_the_lag_is_found(tmp_path: Path) -> None:
    # LinuxCNC's own simulated axis (examples/linuxcnc/axis.hal): pid -> lowpass -> deadzone
    # -> integ, each once a servo period; the dead band acts on the lagged speed. The fit
    # must find that structure (one step a period, the dead band after the lag) and its
    # values: the HAL's lowpass gain 0.0952 a period is tau = 10 ms.
    hal = TwinModel(mode="velocity", gain=1.0, tau1=0.01, deadband=0.2, deadband_after=1.0)
    twin = fit_twin(write_store(tmp_path / "hal.sqlite", model=hal, n_sub=1))
    assert twin.ok, twin.quality.reason
    assert twin.n_sub == 1 and twin.model.deadband_after == 1.0
    assert twin.model.gain == pytest.approx(1.0, rel=0.005)
    assert twin.model.tau1 + twin.model.tau2 == pytest.approx(0.01, rel=0.03)
    assert twin.model.deadband == pytest.approx(0.2, rel=0.03)
    assert twin.quality.nrmse_median < 0.01
    labels = [name for name, _ in twin.quality.structures]
    assert "velocity (one step a period, dead band after the lags)" in labels


def test_a_model_that_cannot_fit_says_so(store: Path) -> None:
    # Only the delay free, the gain fixed 30 % off: the twin must refuse itself in one line.
    twin = fit_twin(store, free=("delay",), max_nrmse=0.05)
    assert not twin.ok
    assert "exceeds 5%" in twin.quality.reason and "\n" not in twin.quality.reason


def test_simulate_gives_the_campaign_metrics(store: Path, twin: Twin) -> None:
    run = twin.simulate({"Pgain": 25.0, "FF1": 0.9}, {"feedrate": 3000.0})
    assert not isinstance(run, list)
    e = run.command - run.feedback
    assert run.max_following_error == pytest.approx(float(np.max(np.abs(e))))
    assert run.rms_following_error == pytest.approx(float(np.sqrt(np.mean(e * e))))
    # The logged move with these gains (held out or fitted) is predicted closely.
    tr = read_traces(store)
    logged = next(m for m in tr.moves if m.gains == {"Pgain": 25.0, "FF1": 0.9}
                  and m.noise == {"feedrate": 3000.0})
    assert nrmse(e, logged.command - logged.feedback) < 0.03
    runs = twin.simulate({"Pgain": 25.0, "FF1": 0.9})
    assert isinstance(runs, list) and [r.noise["feedrate"] for r in runs] == list(FEEDRATES)
    sweep = twin.sweep([{"Pgain": p, "FF1": 1.0} for p in (5.0, 20.0, 40.0)])
    assert sweep.y.shape == (3, 3) and np.all(np.isfinite(sweep.sn))
    assert sweep.sn[2] > sweep.sn[0]  # a stiffer loop tracks better on this axis


def test_simulate_refuses_unknown_gains_and_noise(twin: Twin) -> None:
    with pytest.raises(InputError, match="unknown gain 'KP'"):
        twin.simulate({"KP": 1.0})
    with pytest.raises(InputError, match="gain FF1 missing"):
        twin.simulate({"Pgain": 1.0})
    with pytest.raises(InputError, match="no logged move at noise"):
        twin.simulate({"Pgain": 1.0, "FF1": 1.0}, {"feedrate": 1234.0})


def test_the_newest_moves_are_always_fitted() -> None:
    # The twin strategy's refit weighs the traces nearest its next question: the last
    # ``recent`` finished moves are fitted, never held out nor dropped.
    from types import SimpleNamespace

    from taguchi_tune.twin.fit import _split

    moves = [SimpleNamespace(status="done", noise={"feedrate": 1.0}) for _ in range(30)]
    fit, held = _split(moves, 12, recent=3)  # type: ignore[arg-type]
    assert {27, 28, 29} <= set(fit) and not {27, 28, 29} & set(held)
    assert len(fit) == 12 and held and not set(fit) & set(held)
    # Too few moves to judge a fit with the newest kept: the plain split.
    assert _split(moves[:4], 12, recent=3) == _split(moves[:4], 12)  # type: ignore[arg-type]
    # Identification moves (no noise level, docs/twin.md §6) are always fitted, never held
    # out, on top of the others; the strokes split as they would without them.
    ident = [SimpleNamespace(status="done", noise={}) for _ in range(2)]
    mixed = moves[:3] + ident + moves[3:]
    fit2, held2 = _split(mixed, 12, recent=3)  # type: ignore[arg-type]
    assert {3, 4} <= set(fit2) and not {3, 4} & set(held2)
    shift = [i if i < 3 else i + 2 for i in fit]
    assert sorted(set(fit2) - {3, 4}) == sorted(shift)
    assert held2 == [i if i < 3 else i + 2 for i in held]
