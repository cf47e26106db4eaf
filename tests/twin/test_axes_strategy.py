"""The twin strategy on two axes in one experiment (Design of Experiment II, docs/twin.md §7).

The "machine" runs two axes of the twin's family together (X the twin tests' true axis, Y a
slower one with more dead band), each under LinuxCNC's pid with sensor noise on the logged
feedback; a run that trips on one axis stops both (no measurement for either), as a machine
run does. The strategy sees only the traces. The checks: every joint batch carries each
axis's own candidate (or its held gains), every candidate lies in the bounds and on the grid,
none trips or exceeds the following-error limit, every decision names both axes, the result
is a gain set measured together and better than the start on both axes, a fresh strategy
proposes the same batch from the same history (resume), the budget holds with the last
confirmation in it, and each axis's projection is the single-axis history its own strategy
would see.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from twin_stores import FEEDRATES, TRUE_MODEL, strokes

from taguchi_tune.control.factors import Factor
from taguchi_tune.tuning.base import Batch, Candidate, History, Measured, Stop, StudySpec
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.twin_axes import STRATEGY, AxesTwinDecision, AxesTwinStrategy, project
from taguchi_tune.tuning.windows import Window
from taguchi_tune.twin.laws import Law, apply_law
from taguchi_tune.twin.simulate import run_lanes

FACTORS = (Factor("Pgain", integer=False, lower=1.0, upper=80.0, resolution=0.5),
           Factor("FF1", integer=False, lower=0.0, upper=1.2, resolution=0.01))
AXES = ("X", "Y")
WINDOWS = {(a, f.name): Window.of(f, levels) for a in AXES
           for f, levels in zip(FACTORS, ([15.0, 25.0, 35.0], [0.8, 0.9, 1.0]), strict=True)}
BACKEND = {"kind": "linuxcnc", "mode": "own", "position_unit": "mm",
           "axes": {a: {"pid": f"pid.{a.lower()}", "stroke": 5.0} for a in AXES}}
LIMIT = 1.0  # mm
START = {"X": {"Pgain": 15.0, "FF1": 0.9}, "Y": {"Pgain": 25.0, "FF1": 0.95}}
MODELS = {"X": TRUE_MODEL,
          "Y": TRUE_MODEL.__class__(**{**TRUE_MODEL.__dict__, "tau1": 0.02, "deadband": 0.3})}
BUDGET = 21


def _spec() -> StudySpec:
    return StudySpec("DOE-II paper", "doe2/paper", AXES, FACTORS, "feedrate", FEEDRATES,
                     "machine", "smaller", LIMIT, BACKEND)


class Machine:
    """Runs joint gain sets on both true axes; keeps every axis's traces by key."""

    def __init__(self) -> None:
        self.traces: dict[str, dict[str, np.ndarray]] = {}
        self.max_fe: list[float] = []
        self.rng = np.random.default_rng(5)

    def measure(self, batch: Batch) -> Measured:
        sk = strokes()
        keys = [f"{batch.key}/{c.label}/n{j + 1}" if c.label else f"{batch.key}/n{j + 1}"
                for c in batch.candidates for j in range(len(sk))]
        y: dict[str, np.ndarray] = {}
        tripped = np.zeros(len(keys), bool)
        for a in AXES:
            lanes = [(c.gains[a], j) for c in batch.candidates for j in range(len(sk))]
            res = run_lanes(Law("linuxcnc_pid"), [g for g, _ in lanes], MODELS[a], sk,
                            [j for _, j in lanes], align=1, traces=True, fe_limit=LIMIT)
            assert res.feedback is not None
            for i, key in enumerate(keys):
                n = int(res.n_run[i])
                s = sk[lanes[i][1]]
                cmd, fb = s.command[:n], res.feedback[i, :n] + self.rng.normal(0.0, 2e-4, n)
                seen = np.concatenate([[s.fb0], fb[:-1]])
                out = apply_law(Law("linuxcnc_pid").with_params(**lanes[i][0]), cmd, seen,
                                1e-3, state=[cmd[0], s.fb0, 0, 0, 0, 0, 0, cmd[0] - s.fb0])
                self.traces.setdefault(key, {"t": np.arange(max(2, round(n / 50))) * 0.05})
                self.traces[key] |= {f"{a}.command": cmd.copy(), f"{a}.feedback": fb,
                                     f"{a}.output": out}
                self.max_fe.append(float(res.max_following_error[i]))
            y[a] = res.y.copy()
            tripped |= res.tripped
        # A run that trips on one axis stops the machine: no measurement for either axis.
        shape = (len(batch.candidates), len(sk))
        y = {a: np.where(tripped, np.nan, v).reshape(shape) for a, v in y.items()}
        return Measured(batch, y, tripped=int(tripped.sum()), keys=tuple(keys))


def _strategy(**options: Any) -> AxesTwinStrategy:
    s = build_strategy("twin", StudyContext(
        WINDOWS, {"options": {"budget": BUDGET, "samples": 200, **options}}, "DOE-II paper",
        "per-axis", 7))
    assert isinstance(s, AxesTwinStrategy)
    return s


def _start(machine: Machine) -> History:
    spec = _spec()
    base = machine.measure(Batch("baseline", "start", "doe2/start", (Candidate(START, ""),)))
    return History(spec, spec.measurement(START, {a: base.y[a][0] for a in AXES}),
                   start_keys=base.keys, traces=machine.traces.get)


def test_tunes_every_axis_on_its_own_twin_in_joint_runs() -> None:
    machine = Machine()
    history = _start(machine)
    strategy = _strategy()
    decisions: list[AxesTwinDecision] = []
    while True:
        prop = strategy.propose(history)
        for d in prop.decisions:
            assert isinstance(d.record, AxesTwinDecision)
            decisions.append(d.record)
        if isinstance(prop.next, Stop):
            break
        batch = prop.next
        assert batch.plan["strategy"] == STRATEGY and set(batch.plan["axes"]) == set(AXES)
        for a, part in batch.plan["axes"].items():
            for r, c in enumerate(batch.candidates):
                if "held" in part:
                    assert c.gains[a] == part["gains"]
                else:
                    assert part["plan"].get("strategy") == "twin" or "twin_identify" in part["plan"]
                    assert c.gains[a] == batch.candidates[r % part["rows"]].gains[a]
                for f in FACTORS:
                    v = c.gains[a][f.name]
                    assert f.lower <= v <= f.upper
                    assert abs(v / f.resolution - round(v / f.resolution)) < 1e-9
        again = _strategy().propose(history).next
        assert isinstance(again, Batch) and again.candidates == batch.candidates
        assert again.plan == batch.plan
        history = history.then(machine.measure(batch))
    n = len(FEEDRATES)
    assert sum(len(m.batch.candidates) * n for m in history.batches) <= BUDGET
    assert not any(m.tripped for m in history.batches) and max(machine.max_fe) <= LIMIT
    # The first decision speaks for both axes, in one line, with each axis's numbers.
    first = decisions[0]
    assert set(first.axes) == set(AXES)
    line = first.describe()
    assert "\n" not in line and "X " in line and "Y " in line
    back = AxesTwinDecision.from_json(first.to_json())
    assert back.describe() == line
    # The result was measured together, and beats the start on both axes.
    result = strategy.result(history)
    rows = [c.gains for m in history.batches for c in m.batch.candidates]
    assert result.gains in rows
    for a in AXES:
        assert result.sn[a] > history.start.sn[a] + 0.5, (a, result.sn, history.start.sn)
    assert "every axis held" in prop.next.reason or "budget" in prop.next.reason
    summary = strategy.summary(history)
    assert set(summary["axes"]) == set(AXES)


def test_each_axis_sees_its_own_single_axis_history() -> None:
    machine = Machine()
    history = _start(machine)
    strategy = _strategy()
    prop = strategy.propose(history)
    assert isinstance(prop.next, Batch)
    history = history.then(machine.measure(prop.next))
    for a in AXES:
        own = project(history, a)
        assert own.spec.axes == (a,) and own.start.gains == {a: START[a]}
        (m,) = own.batches
        part = prop.next.plan["axes"][a]
        assert m.batch.plan == part["plan"] and m.batch.key == part["key"]
        assert [c.gains for c in m.batch.candidates] == [
            {a: c.gains[a]} for c in prop.next.candidates[:part["rows"]]]
        np.testing.assert_array_equal(m.y[a], history.batches[0].y[a][:part["rows"]])
        assert m.keys == history.batches[0].keys[:part["rows"] * len(FEEDRATES)]
