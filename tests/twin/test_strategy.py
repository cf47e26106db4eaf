"""The twin strategy (docs/twin.md §6) on a machine that is a known member of the twin's family.

The "machine" is the twin's kernel on ``twin_stores.TRUE_MODEL`` under LinuxCNC's pid with
sensor noise on the logged feedback (what ``twin_stores.write_store`` logs); the strategy sees
only its traces through the history. The checks: the first fit is ok and its best candidate is
confirmed within the interval (the machine equals the family, so the prediction must hold),
every candidate lies in the bounds and on the grid, none exceeds the following-error limit or
trips on the machine, the result is measured and not worse than the start, a fresh strategy
proposes the same batch from the same history (resume), unknown options fail, a backend
without traces falls back to the Taguchi rule with its reason in one line.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError
from twin_stores import FEEDRATES, TRUE_MODEL, strokes

from taguchi_tune.control.factors import Factor
from taguchi_tune.errors import InputError
from taguchi_tune.tuning._search import evaluations
from taguchi_tune.tuning.base import Batch, Candidate, History, Measured, Stop, StudySpec
from taguchi_tune.tuning.registry import StudyContext, build_strategy, strategy_options
from taguchi_tune.tuning.twin import Found, TwinOptions, TwinStrategy
from taguchi_tune.tuning.windows import Window
from taguchi_tune.twin.laws import Law, apply_law
from taguchi_tune.twin.simulate import run_lanes

FACTORS = (Factor("Pgain", integer=False, lower=1.0, upper=80.0, resolution=0.5),
           Factor("FF1", integer=False, lower=0.0, upper=1.2, resolution=0.01))
WINDOWS = {("X", "Pgain"): Window.of(FACTORS[0], [15.0, 25.0, 35.0]),
           ("X", "FF1"): Window.of(FACTORS[1], [0.8, 0.9, 1.0])}
BACKEND = {"kind": "linuxcnc", "mode": "own", "position_unit": "mm",
           "axes": {"X": {"pid": "pid.x", "stroke": 5.0}}}
LIMIT = 1.0  # mm: the safety limit the candidates must respect
START = {"X": {"Pgain": 15.0, "FF1": 0.9}}


def _spec(backend: dict[str, Any] | None = None) -> StudySpec:
    return StudySpec("DOE-I X", "doe1/X", ("X",), FACTORS, "feedrate", FEEDRATES, "axis",
                     "smaller", LIMIT, BACKEND if backend is None else backend)


class Machine:
    """Runs gain sets on the true axis and keeps the traces by key (the store's role)."""

    def __init__(self) -> None:
        self.traces: dict[str, dict[str, np.ndarray]] = {}
        self.max_fe: list[float] = []
        self.rng = np.random.default_rng(3)

    def measure(self, spec: StudySpec, batch: Batch) -> Measured:
        sk = strokes()
        keys, lanes = [], []
        for c in batch.candidates:
            for j in range(len(sk)):
                keys.append(f"{batch.key}/{c.label}/n{j + 1}" if c.label else
                            f"{batch.key}/n{j + 1}")
                lanes.append((c.gains["X"], j))
        res = run_lanes(Law("linuxcnc_pid"), [g for g, _ in lanes], TRUE_MODEL, sk,
                        [j for _, j in lanes], align=1, traces=True, fe_limit=LIMIT)
        assert res.feedback is not None and res.output is not None
        for i, key in enumerate(keys):
            n = int(res.n_run[i])
            s = sk[lanes[i][1]]
            cmd = s.command[:n]
            fb = res.feedback[i, :n] + self.rng.normal(0.0, 2e-4, n)
            # The logged output is the law on the noisy feedback, as a real pid computes it.
            seen = np.concatenate([[s.fb0], fb[:-1]])
            out = apply_law(Law("linuxcnc_pid").with_params(**lanes[i][0]), cmd, seen, 1e-3,
                            state=[cmd[0], s.fb0, 0, 0, 0, 0, 0, cmd[0] - s.fb0])
            # The 50 ms log's times, as the simulator logs them (one point per 50 periods).
            self.traces[key] = {"t": np.arange(max(2, round(n / 50))) * 0.05,
                                "X.command": cmd.copy(),
                                "X.feedback": fb, "X.output": out}
            self.max_fe.append(float(res.max_following_error[i]))
        y = np.where(res.tripped, np.nan, res.y).reshape(len(batch.candidates), len(sk))
        return Measured(batch, {"X": y}, tripped=int(res.tripped.sum()), keys=tuple(keys))


def _start(spec: StudySpec, machine: Machine) -> History:
    base = machine.measure(spec, Batch("baseline", "baseline", "doe1/X/initial",
                                       (Candidate(START, ""),)))
    return History(spec, spec.measurement(START, {"X": base.y["X"][0]}),
                   start_keys=base.keys, traces=machine.traces.get)


def _strategy(**options: Any) -> TwinStrategy:
    s = build_strategy("twin", StudyContext(WINDOWS, {"options": {"budget": 18, **options}},
                                            "DOE-I X", "per-axis", 7))
    assert isinstance(s, TwinStrategy)
    return s


@pytest.mark.parametrize(("stop_on", "explore"), [("cautious", 0.0), ("either", 0.0),
                                                  ("either", 0.5)])
def test_tunes_on_the_twin_confirms_and_never_sends_an_unsafe_candidate(stop_on: str,
                                                                        explore: float) -> None:
    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    strategy = _strategy(samples=300, stop_on=stop_on, explore=explore)
    records: list[dict[str, Any]] = []
    while True:
        prop = strategy.propose(history)
        records += [d.record.to_json() | {"describe": d.record.describe()}
                    for d in prop.decisions]
        if isinstance(prop.next, Stop):
            break
        batch = prop.next
        assert batch.plan["strategy"] == "twin", batch.plan
        for c in batch.candidates:
            for f in FACTORS:
                v = c.gains["X"][f.name]
                assert f.lower <= v <= f.upper
                assert abs(v / f.resolution - round(v / f.resolution)) < 1e-9
        # Resume: a fresh strategy asks the same from the same history.
        again = _strategy(samples=300, stop_on=stop_on, explore=explore).propose(history).next
        assert isinstance(again, Batch) and again.candidates == batch.candidates
        history = history.then(machine.measure(spec, batch))
    assert records and records[0]["kind"] == "twin-batch"
    first = records[0]
    best = next(iter(first["predicted_sn"]))
    assert abs(first["predicted_sn"][best] - first["measured_sn"][best]) <= first[
        "half_width_db"], first
    assert first["confirmed"] and "confirmed" in first["describe"]
    # After a confirmation (and min_rounds twin batches) the twin asks the machine again only
    # while it predicts a gain of min_gain_db over the best measured set; it stops when it
    # predicts none (with ``explore`` too: the bonus ranks the candidates, the gain is
    # judged on the highest corrected S/N of any, recorded as ``best_predicted_sn``, which
    # the one sent may not be). The bonus is recorded, never negative; without ``explore``,
    # none.
    measured = [spec.sn_of(history.start.y["X"])]
    previous_confirmed = False
    for i, m in enumerate(history.batches):
        label = m.batch.candidates[0].label
        plan = m.batch.plan
        bonus = plan["explore_db"][label] if explore else 0.0
        assert bonus >= 0.0 and ("explore_db" in plan) == (explore > 0)
        best_predicted = plan["best_predicted_sn"] if explore else plan["predicted_sn"][label]
        assert best_predicted >= plan["predicted_sn"][label]
        if previous_confirmed and i >= strategy.options.min_rounds:
            assert best_predicted > max(measured) + strategy.options.min_gain_db
        measured.append(spec.sn_of(m.y["X"][0]))
        previous_confirmed = abs(measured[-1] - plan["predicted_sn"][label]) <= plan[
            "half_width_db"]
    assert (prop.next.reason.startswith("the machine confirmed the twin, and the twin "
                                        "predicts nothing")
            or "budget" in prop.next.reason), prop.next.reason
    assert max(machine.max_fe) <= LIMIT and not any(
        m.tripped for m in history.batches)
    result = strategy.result(history)
    assert result.sn["X"] >= history.start.sn["X"] + 1.0  # the start is far from the optimum
    assert strategy.summary(history)["fallback"] is None


def test_with_explore_the_stop_rule_reads_the_highest_corrected_sn_not_the_one_sent(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Run to the twin's own stop ("nothing better predicted"), then ask again with a search
    # whose bonus-ranked first candidate is predicted below the best measured but another
    # candidate above it: the study goes on (the candidate sent is the bonus's choice);
    # with the highest below the best measured as well, it stops.
    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    strategy = _strategy(samples=300, explore=0.5, budget=36)
    while isinstance((prop := strategy.propose(history)).next, Batch):
        history = history.then(machine.measure(spec, prop.next))
    assert "predicts nothing" in prop.next.reason, prop.next.reason
    top = max(e.value for e in evaluations(history) if e.complete)
    real = TwinStrategy._search

    def search(best: float) -> Any:
        def fake(self: TwinStrategy, *args: Any, **kwargs: Any) -> Found:
            found = real(self, *args, **kwargs)
            return found._replace(chosen=[(found.chosen[0][0], top - 1.0)], best=best)
        return fake

    monkeypatch.setattr(TwinStrategy, "_search", search(top + 1.0))
    goes_on = strategy.propose(history).next
    assert isinstance(goes_on, Batch)
    assert goes_on.plan["best_predicted_sn"] == top + 1.0
    assert goes_on.plan["predicted_sn"]["c1"] == top - 1.0
    monkeypatch.setattr(TwinStrategy, "_search", search(top))
    stops = strategy.propose(history).next
    assert isinstance(stops, Stop) and f"best candidate {top:.2f}" in stops.reason


def test_no_traces_falls_back_to_the_taguchi_rule_in_one_line() -> None:
    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    blind = History(spec, history.start, start_keys=history.start_keys)  # no trace source
    prop = _strategy(budget=36).propose(blind)
    assert isinstance(prop.next, Batch) and prop.next.role == "stage"
    why = prop.next.plan["twin_fallback"]
    assert why.startswith("twin not used:") and "logged no traces" in why and "\n" not in why


def test_a_backend_the_twin_does_not_read_falls_back() -> None:
    machine = Machine()
    history = _start(_spec({"kind": "manual"}), machine)
    prop = _strategy(budget=36).propose(history)
    assert isinstance(prop.next, Batch)
    assert "not of the manual backend" in prop.next.plan["twin_fallback"]


@pytest.mark.parametrize(("options", "word"), [({"nope": 1}, "nope"), ({"batch": 0}, "batch"),
                                               ({"reach": "far"}, "reach")])
def test_bad_options_name_the_key(options: dict[str, Any], word: str) -> None:
    with pytest.raises(InputError) as refused:
        _strategy(**options)
    assert refused.value.about == ("options", word), refused.value


def test_options_are_strict_and_frozen() -> None:
    o = strategy_options("twin", {"options": {"reach": 1, "bounds": {"Pgain": [5, 40]}}})
    assert isinstance(o, TwinOptions)
    assert o.reach == 1.0 and o.bounds == {"Pgain": (5.0, 40.0)}
    with pytest.raises(ValidationError, match="frozen"):
        o.reach = 2.0  # type: ignore[misc]


def test_a_decision_with_a_tripped_candidate_reads_back_from_the_store() -> None:
    # The store writes canonical JSON, where a tripped candidate's -inf S/N is null: status,
    # report and the live page read the typed record back from that.
    import math

    from taguchi_tune.campaign._records import dump_json, load_json
    from taguchi_tune.tuning.base import read_decision
    from taguchi_tune.tuning.twin import TwinDecision

    d = TwinDecision(batch=1, fit="fit ok", predicted_sn={"t1": 40.9, "t2": 39.0},
                     measured_sn={"t1": -math.inf, "t2": 34.8}, half_width_db=0.5,
                     confirmed=False, next="fallback", reason="the refitted twin does not fit")
    stored = load_json(dump_json(d.to_json()))
    assert stored["measured_sn"]["t1"] is None
    back = read_decision(stored)
    assert back == d and "measured -inf dB" in back.describe()


def test_the_simulator_logs_servo_traces_for_a_twin_campaign(tmp_path: Any) -> None:
    # A twin study on the built-in simulator just works: its servo-period log is turned on
    # and written into the campaign (the store records what ran); a Taguchi campaign keeps
    # the simulator's default (no servo-period log).
    from paper_campaign import paper_campaign_text

    from taguchi_tune.campaign.config import load_campaign, resolve_traces

    text = paper_campaign_text()
    head, rest = text.split('strategy = "taguchi"\n', 1)
    twin = tmp_path / "twin.toml"
    twin.write_text(head + 'strategy = "twin"\n\n' + rest[rest.index("[doe2]"):])
    plain = tmp_path / "plain.toml"
    plain.write_text(text)
    config = resolve_traces(*load_campaign(twin))
    assert config.backend.model_dump().get("servo_traces") is True
    assert config.to_document()["backend"]["servo_traces"] is True
    config = resolve_traces(*load_campaign(plain))
    assert "servo_traces" not in config.backend.model_dump()


def test_identifies_on_the_taguchi_array_first_then_tunes_on_the_twin() -> None:
    # identify = "taguchi", with room for it: the first batch is the Taguchi rule's first L9
    # around the start (the moves the twin is identified on); the twin's batches follow,
    # inside the bounds, safe.
    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    strategy = _strategy(budget=36, samples=300, identify="taguchi")
    first = strategy.propose(history).next
    assert isinstance(first, Batch) and "twin_identify" in first.plan
    assert len(first.candidates) == 9 and first.plan.get("strategy") != "twin"
    levels = {c.gains["X"]["Pgain"] for c in first.candidates}
    assert levels == {15.0, 25.0, 35.0}  # the first window's levels
    history = history.then(machine.measure(spec, first))
    rounds = 0
    while True:
        prop = strategy.propose(history)
        if isinstance(prop.next, Stop):
            break
        assert prop.next.plan["strategy"] == "twin"
        rounds += 1
        history = history.then(machine.measure(spec, prop.next))
    # The array is the user's first window (one of its rows, at the lowest Pgain and FF1,
    # exceeds this machine's tight limit as it would under the Taguchi rule); the twin's own
    # candidates never do.
    twin_batches = history.batches[1:]
    assert rounds >= 1 and not any(m.tripped for m in twin_batches)
    assert max(machine.max_fe[-3 * rounds:]) <= LIMIT
    assert 27 + 3 * rounds <= 36


def _region_case() -> tuple[History, TwinStrategy, Any, np.ndarray, np.ndarray]:
    """The start measured, a strategy with ``growth = 2``, a stand-in twin (its law and factor
    map are all the region reads), the start in box coordinates and unit spans."""
    from types import SimpleNamespace

    history = _start(_spec(), Machine())
    strategy = _strategy(growth=2.0)
    twin = SimpleNamespace(law=Law("linuxcnc_pid"), factor_map={"Pgain": "Pgain", "FF1": "FF1"})
    return history, strategy, twin, strategy.box.point(START), np.ones(strategy.box.dim)


def test_the_trust_region_grows_over_the_gains_held_clean_and_stops_below_a_trip() -> None:
    history, strategy, twin, centre, span = _region_case()
    slots = list(strategy.box.slots)
    kp, ff = slots.index(("X", "Pgain")), slots.index(("X", "FF1"))
    reach = strategy.options.reach
    _, hi = strategy._region(history, centre, span, reach, twin)
    # Pgain: twice the first window's top (35, above the start's 15); FF1 feeds the
    # command alone: up to its bound.
    assert hi[kp] == pytest.approx((2 * 35.0 - 1.0) / (80.0 - 1.0))
    assert hi[ff] == 1.0
    # A trip at Pgain 60 (above every clean value): the region stops a tenth below it.
    trip = Batch("trial", "t", "doe1/X/t", (Candidate({"X": {"Pgain": 60.0, "FF1": 0.9}},
                                                      "c1"),))
    tripped = history.then(Measured(trip, {"X": np.full((1, 3), np.nan)}, tripped=3,
                                    keys=("a", "b", "c")))
    _, hi = strategy._region(tripped, centre, span, reach, twin)
    assert hi[kp] == pytest.approx((54.0 - 1.0) / (80.0 - 1.0))
    # After a miss the growth shrinks with the reach: 1 + (2 - 1) / 2 = 1.5 x 35.
    _, hi = strategy._region(history, centre, span, reach / 2, twin)
    assert hi[kp] == pytest.approx((1.5 * 35.0 - 1.0) / (80.0 - 1.0))


def test_the_region_halves_when_the_twin_promised_more_and_holds_when_it_promised_less(
) -> None:
    # A trust region shrinks when the step gave less than the model promised; a twin that was
    # pessimistic (the machine measured its best above the interval) keeps the region.
    history, strategy, _, _, _ = _region_case()
    reach = strategy.options.reach
    start_y = np.asarray(history.start.y["X"], dtype=float).reshape(1, -1)

    def measured(db: float) -> History:
        # The twin predicted the start's S/N + 1 dB, interval ±0.5 dB; the machine measured
        # the start's S/N + db (y scaled: S/N smaller-the-better moves by -20 log10).
        plan = {"strategy": "twin", "half_width_db": 0.5, "reach": reach, "fit": "ok",
                "predicted_sn": {"c1": history.start.sn["X"] + 1.0}}
        batch = Batch("trial", "twin 1", "doe1/X/w1",
                      (Candidate({"X": {"Pgain": 20.0, "FF1": 0.9}}, "c1"),), plan)
        return history.then(Measured(batch, {"X": start_y * 10 ** (-db / 20)}, tripped=0,
                                     keys=("w/a", "w/b", "w/c")))

    assert strategy._reach(measured(1.2)) == reach  # confirmed, inside the region
    assert strategy._reach(measured(0.2)) == reach / 2  # 0.3 dB below the interval
    assert strategy._reach(measured(3.0)) == reach  # 1.5 dB above it: the twin pessimistic


def test_a_gain_set_measured_far_worse_bounds_the_region_and_leaves_the_fit() -> None:
    history, strategy, twin, centre, span = _region_case()
    kp = list(strategy.box.slots).index(("X", "Pgain"))
    # A twin candidate at Pgain 60 the machine measured 3 dB below the start, the twin having
    # predicted 10 dB above it: the S/N turned down past the gains held (an instability the
    # family lacks). The region stops half way from the first window's top (35) to it.
    far = Batch("trial", "twin 1", "doe1/X/w1", (Candidate({"X": {"Pgain": 60.0, "FF1": 0.9}},
                                                           "c1"),),
                {"strategy": "twin", "half_width_db": 0.5,
                 "predicted_sn": {"c1": history.start.sn["X"] + 10.0}})
    start_y = np.asarray(history.start.y["X"], dtype=float).reshape(1, -1)
    worse = history.then(Measured(far, {"X": start_y * 10 ** (3 / 20)}, tripped=0,
                                  keys=("w/a", "w/b", "w/c")))
    _, hi = strategy._region(worse, centre, span, strategy.options.reach, twin)
    assert hi[kp] == pytest.approx((0.5 * (35.0 + 60.0) - 1.0) / (80.0 - 1.0))
    # Its moves are kept out of the next fit; a candidate measured within twice the
    # interval is not.
    assert strategy._unmodelled(worse) == {"w/a", "w/b", "w/c"}
    near = Batch("trial", "twin 1", "doe1/X/w1", far.candidates,
                 {"strategy": "twin", "half_width_db": 0.5,
                  "predicted_sn": {"c1": history.start.sn["X"] - 3.5}})
    fine = history.then(Measured(near, {"X": start_y * 10 ** (3 / 20)}, tripped=0,
                                 keys=("w/a", "w/b", "w/c")))
    assert strategy._unmodelled(fine) == set()


def test_a_version_1_decision_still_reads_back() -> None:
    # Stores written before the candidates' gains and the fit's NRMSE were kept.
    import math

    from taguchi_tune.tuning.base import read_decision
    from taguchi_tune.tuning.twin import TwinDecision

    v1 = {"kind": "twin-batch", "version": 1, "batch": 2, "fit": "fit ok",
          "predicted_sn": {"c1": 35.0}, "measured_sn": {"c1": 34.8}, "half_width_db": 0.5,
          "confirmed": True, "next": "stop", "reason": "the machine confirmed"}
    back = read_decision(v1)
    assert isinstance(back, TwinDecision) and back.confirmed and back.candidates == {}
    assert math.isnan(back.nrmse)
    v2 = TwinDecision(batch=2, fit="fit ok", predicted_sn={"c1": 35.0},
                      measured_sn={"c1": 34.8}, half_width_db=0.5, confirmed=True, next="stop",
                      reason="r", candidates={"c1": {"X": {"Pgain": 20.0, "FF1": 0.9}}},
                      nrmse=0.04)
    assert read_decision(v2.to_json()) == v2 and v2.to_json()["version"] == 2


def test_the_region_grows_only_from_confirmed_candidates_with_anchor_confirmed() -> None:
    # A twin candidate the machine measured better than the start but far from its
    # prediction (a miss) does not move a "confirmed" region on; a confirmed one does.
    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    strategy = _strategy(anchor="confirmed")
    better = {"X": {"Pgain": 30.0, "FF1": 1.0}}
    batch = Batch("trial", "twin 1", "doe1/X/w1", (Candidate(better, "c1"),),
                  {"strategy": "twin", "predicted_sn": {"c1": 99.0}, "half_width_db": 0.5})
    measured = machine.measure(spec, batch)
    missed = history.then(measured)
    assert spec.sn_of(measured.y["X"][0]) > history.start.sn["X"]  # it is the best measured
    assert strategy._confirmed_best(missed) == START
    sn = spec.sn_of(measured.y["X"][0])
    hit = Batch("trial", "twin 1", "doe1/X/w1", (Candidate(better, "c1"),),
                {"strategy": "twin", "predicted_sn": {"c1": sn + 0.1}, "half_width_db": 0.5})
    confirmed = history.then(Measured(hit, measured.y, keys=measured.keys))
    assert strategy._confirmed_best(confirmed) == better


def test_a_budget_too_small_for_the_identification_says_so() -> None:
    # identify = "taguchi" with 12 experiments: the L9 (27) and a twin batch do not fit; the
    # first twin batch says the identification was skipped, and why, in one line.
    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    first = _strategy(budget=12, identify="taguchi", samples=200).propose(history).next
    assert isinstance(first, Batch) and first.plan["strategy"] == "twin"
    assert first.note.startswith("identification skipped: the budget of 12 experiments")
    assert "\n" not in first.note
    plain = _strategy(budget=12, samples=200).propose(history).next
    assert isinstance(plain, Batch) and plain.note == ""


@pytest.mark.parametrize("growth", [None, 1.5])
def test_a_ball_trust_region_keeps_every_candidate_within_reach_of_the_best(
        growth: float | None) -> None:
    # shape = "ball" (Design of Experiment II's default): the gains move together at most
    # `reach` window spans (Euclidean) from the best measured set; one gain alone may go to
    # the box's edge, several together a shorter way; with a growth region too.
    from taguchi_tune.tuning._search import best_measured

    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    strategy = _strategy(samples=200, growth=growth, reach=0.5, shape="ball")
    spans = {f: WINDOWS[("X", f)].levels[-1] - WINDOWS[("X", f)].levels[0]
             for f in ("Pgain", "FF1")}
    for _ in range(3):
        prop = strategy.propose(history)
        if isinstance(prop.next, Stop):
            break
        best = best_measured(history).gains["X"]
        for c in prop.next.candidates:
            z = [(c.gains["X"][f] - best[f]) / spans[f] for f in spans]
            # Within the ball, up to the grid's rounding (half a resolution per gain).
            slack = float(np.hypot(*[0.5 * f.resolution / spans[f.name] for f in FACTORS]))
            assert float(np.hypot(*z)) <= 0.5 + slack, (c.gains, best)
        history = history.then(machine.measure(spec, prop.next))
    assert history.batches


def test_a_kept_earlier_fit_does_not_stop_the_study_on_nothing_better() -> None:
    # "Nothing better predicted" ends the study only from a twin refitted on the newest
    # traces: a twin whose refit failed the gate (an earlier batch's fit kept) has not seen
    # the gains the machine reached since, and its best candidate is sent instead.
    spec, machine = _spec(), Machine()
    history = _start(spec, machine)
    strategy = _strategy(samples=300, budget=36)
    while True:
        prop = strategy.propose(history)
        if isinstance(prop.next, Stop):
            break
        history = history.then(machine.measure(spec, prop.next))
    assert prop.next.reason.startswith("the machine confirmed the twin, and the twin predicts "
                                       "nothing"), prop.next.reason

    class RefitFails(TwinStrategy):
        def _fit(self, history: History, upto: int | None = None) -> tuple[Any, str]:
            twin, note = super()._fit(history, upto)
            if upto is None:  # the refit on every trace: over the gate
                twin = replace(twin, quality=replace(twin.quality, ok=False,
                                                     reason="held-out NRMSE 40% exceeds 25%"))
            return twin, note

    stale = RefitFails(WINDOWS, strategy.options, 7)
    again = stale.propose(history)
    assert isinstance(again.next, Batch), again.next
    assert again.next.plan["fit"].startswith("refit not used (held-out NRMSE 40% exceeds 25%)")
    assert again.next.plan["fit_upto"] < len(history.batches)


def test_the_local_discrepancy_follows_the_machine_near_the_gain_sets_it_measured() -> None:
    history, _, _, _, _ = _region_case()
    strategy = _strategy(discrepancy="local")
    # A stand-in twin that predicts 30 dB everywhere: the errors are the measured S/N - 30.
    strategy._predict = lambda twin, h, sets: (  # type: ignore[method-assign]
        np.full(len(sets), 30.0), np.ones(len(sets), dtype=bool))
    start_y = np.asarray(history.start.y["X"], dtype=float).reshape(1, -1)
    start_sn = history.start.sn["X"]
    # Four gain sets measured 2, 1, -1 and 0 dB from the start (a Taguchi-like batch: no
    # predictions, so none is a miss).
    rows = [({"X": {"Pgain": p, "FF1": f}}, db) for p, f, db in
            [(25.0, 0.9, 2.0), (35.0, 0.9, 1.0), (15.0, 1.0, -1.0), (25.0, 1.0, 0.0)]]
    batch = Batch("trial", "rows", "doe1/X/r", tuple(Candidate(g, f"r{i}") for i, (g, _) in
                                                      enumerate(rows)), {})
    y = np.vstack([start_y * 10 ** (-db / 20) for _, db in rows])
    measured = history.then(Measured(batch, {"X": y}, tripped=0,
                                     keys=tuple(f"r/{i}" for i in range(3 * len(rows)))))
    centre = strategy.box.point(START)
    scale = np.maximum(strategy._span(), 1e-12)

    def z(g: dict[str, dict[str, float]]) -> np.ndarray:
        return ((strategy.box.point(g) - centre) / scale)[None, :]

    correction, spread, coef = strategy._correction(None, measured, centre, scale)
    assert coef is None and np.isfinite(spread)
    errors = {str(g): start_sn + db - 30.0 for g, db in [(START, 0.0), *rows]}
    median = float(np.median(list(errors.values())))
    # Near each measured gain set the correction leans to what the machine said there.
    for g, db in rows:
        here = float(correction(z(g))[0])
        assert (here - median) * (start_sn + db - 30.0 - median) >= 0.0, (g, here)
    best = float(correction(z(rows[0][0]))[0])
    assert best > median + 0.3
    # Far from every one, the median.
    far = strategy.box.point({"X": {"Pgain": 80.0, "FF1": 0.0}})
    assert float(correction(((far - centre) / scale)[None, :] * 20.0)[0]) == pytest.approx(
        median, abs=1e-9)
    # A twin candidate the machine measured far below its prediction (6 dB under the start,
    # predicted 10 above; left out of the fit): around it the twin is distrusted.
    miss_gains = {"X": {"Pgain": 30.0, "FF1": 0.95}}
    miss = Batch("trial", "twin 1", "doe1/X/w1", (Candidate(miss_gains, "c1"),),
                 {"strategy": "twin", "half_width_db": 0.5, "predicted_sn": {"c1":
                                                                             start_sn + 10.0}})
    missed = measured.then(Measured(miss, {"X": start_y * 10 ** (6 / 20)}, tripped=0,
                                    keys=("w/a", "w/b", "w/c")))
    assert strategy._unmodelled(missed) == {"w/a", "w/b", "w/c"}
    again, _, _ = strategy._correction(None, missed, centre, scale)
    assert float(again(z(miss_gains))[0]) < float(correction(z(miss_gains))[0]) - 1.0
