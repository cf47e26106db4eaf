"""Strategies own their options (docs/campaigns.md, "Strategies"): each strategy's pydantic model
validates the study's section, unknown keys fail for every strategy naming the key and its line;
decisions are typed records with a versioned JSON form; a strategy object runs like a backend
object."""

from __future__ import annotations

import subprocess
import tomllib

import pytest
from cli_runs import CLI
from paper_campaign import analytic_paper_text

import taguchi_tune as tt
from taguchi_tune.campaign.config import DOE2_TAGUCHI_OPTIONS, campaign_from_dict
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.errors import InputError
from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    History,
    Measurement,
    OtherDecision,
    Proposal,
    Stop,
    Strategy,
    read_decision,
)
from taguchi_tune.tuning.registry import StudyContext, build_strategy, strategy_options
from taguchi_tune.tuning.taguchi import StageDecision, TaguchiOptions
from taguchi_tune.tuning.windows import StageRule, Window

WINDOWS = {("X", "KP"): Window("KP", (40.0, 70.0, 100.0)),
           ("X", "KI"): Window("KI", (1.0, 3.0, 5.0))}


def _refused(tmp_path, replace: dict[str, str]) -> str:
    """Run ``taguchi-tune run`` on the analytic paper campaign edited by ``replace``."""
    path = tmp_path / "c.toml"
    path.write_text(analytic_paper_text(**replace))
    store = tmp_path / "s.sqlite"
    proc = subprocess.run([*CLI, "run", str(path), "--store", str(store)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not store.exists() and list(tmp_path.iterdir()) == [path]  # nothing written
    return proc.stderr


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(needle))


def test_a_peer_refuses_the_taguchi_keys_naming_the_key_and_its_line(tmp_path):
    err = _refused(tmp_path, {'strategy = "taguchi"': 'strategy = "random"'})
    text = analytic_paper_text()
    # The first Taguchi key of [doe1] the paper campaign sets, at its own line.
    assert f"line {_line_of(text, 'array = ')}" in err and "'doe1.array'" in err
    assert "strategy random: unknown option array" in err


def test_taguchi_refuses_an_unknown_option_and_a_bad_rule_value(tmp_path):
    err = _refused(tmp_path, {'[doe1.options]\nvertex = "off"': '[doe1.options]\nvertx = "off"'})
    assert "'doe1.options.vertx'" in err and "unknown option vertx" in err
    err = _refused(tmp_path, {"weak_fraction = 0.12": "weak_fraction = 1.5"})
    assert "'doe1.rule.weak_fraction'" in err and "less than or equal to 1" in err
    err = _refused(tmp_path, {"max_stages = 4": "max_stages = true"})
    assert "'doe1.max_stages'" in err and "boolean where a number" in err


def test_an_unknown_strategy_of_either_study_is_one_line_at_load(tmp_path):
    # Design of Experiment II's strategy is built only after Design of Experiment I ran: its
    # name is checked when the file is loaded all the same.
    edited = analytic_paper_text(**{"[doe2.options]": '[doe2.options]\nstrategy = "x"'})
    edited = edited.replace('[doe2.options]\nstrategy = "x"\n', "").replace(
        "[doe2.rule]", 'strategy = "annealing"\n\n[doe2.rule]')
    path = tmp_path / "c.toml"
    path.write_text(edited)
    proc = subprocess.run([*CLI, "run", str(path), "--store", str(tmp_path / "s.sqlite")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "'doe2.strategy'" in proc.stderr and "unknown strategy 'annealing'" in proc.stderr
    assert f"line {_line_of(edited, 'strategy = ' + chr(34) + 'annealing')}," in proc.stderr


def test_options_come_from_the_section_and_its_table_with_defaults_underneath():
    options = strategy_options("taguchi", {"max_stages": 3, "options": {"vertex": "both"},
                                           "noise": {"f": [1.0]}, "enabled": True})
    assert isinstance(options, TaguchiOptions)
    assert (options.max_stages, options.vertex, options.min_gain_db) == (3, "both", 0.5)
    doe2 = strategy_options("taguchi", {"stages": 5}, DOE2_TAGUCHI_OPTIONS)
    assert (doe2.max_stages, doe2.min_gain_db, doe2.vertex) == (5, 0.0, "off")
    assert doe2.rule.narrow_factor == 2.0 and doe2.rule.step_growth == 1.0
    with pytest.raises(InputError, match="given twice") as exc:
        strategy_options("taguchi", {"max_stages": 3, "options": {"max_stages": 2}})
    assert exc.value.about == ("options", "max_stages")
    with pytest.raises(InputError, match="unknown option rule.narrow") as exc:
        strategy_options("taguchi", {"rule": {"narrow": 2.0}})
    assert exc.value.about == ("rule", "narrow")
    with pytest.raises(InputError, match="unknown option min_gain_db") as exc:
        strategy_options("nelder-mead", {"min_gain_db": 0.5})
    with pytest.raises(InputError, match="n_startup applies to sampler gp only"):
        strategy_options("optuna", {"options": {"n_startup": 4}})


def test_one_stage_rule_validates_its_own_ranges():
    with pytest.raises(ValueError, match="narrow_factor"):
        StageRule(narrow_factor=0.5)
    with pytest.raises(ValueError, match="extra"):
        StageRule(narrow=2.0)  # type: ignore[call-arg]


def test_a_stored_peer_campaign_of_the_earlier_form_still_reads():
    """Earlier releases stored the Taguchi defaults in every section, whatever the strategy."""
    data = tomllib.loads(analytic_paper_text(**{'strategy = "taguchi"': 'strategy = "random"'}))
    data["doe1"].pop("options")
    data["doe1"] |= {"array": "auto", "max_stages": 4, "min_gain_db": 0.5,
                     "rule": StageRule().model_dump()}
    config = campaign_from_dict(data)
    assert config.doe1.strategy == "random" and config.doe1.max_stages is None
    data["doe1"]["max_stages"] = 3  # not the stored form: a person's keys, refused
    with pytest.raises(InputError, match="'doe1.array': strategy random: unknown option array"):
        campaign_from_dict(data)


def _stage_decision() -> StageDecision:
    from taguchi_tune.tuning.windows import WindowDecision

    old, new = WINDOWS[("X", "KP")], Window("KP", (100.0, 130.0, 160.0))
    move = WindowDecision("KP", "shift-up", 3, 100.0, old, new, "S/N still rising")
    return StageDecision(stage=1, name="DOE-I X stage 1", windows={"X.KP": [40.0, 70.0, 100.0]},
                         predicted_sn={"X": 31.5}, confirmed_sn={"X": 30.9}, best_run=8,
                         best_run_sn={"X": 31.2}, chosen="best-run", adopted=True,
                         sn_before=28.0, sn_after=31.2, gain_db=3.2, penalised=0,
                         gains={"X": {"KP": 100.0}}, window_decisions=(("X", move),))


def test_a_stage_decision_round_trips_through_its_versioned_json():
    d = _stage_decision()
    doc = d.to_json()
    assert (doc["kind"], doc["version"], doc["chosen"], doc["choice"]) == (
        "taguchi-stage", 1, "best run 8", "best-run")
    back = read_decision(doc)
    assert isinstance(back, StageDecision) and back.to_json() == doc
    assert d.describe() == ("best run 8: +3.20 dB, adopted; next windows X.KP 100/130/160")
    legacy = {k: v for k, v in doc.items() if k not in ("kind", "version", "choice")}
    old = read_decision(legacy)  # a store written before decisions had a version
    assert isinstance(old, StageDecision) and old.chosen == "best-run"
    assert old.describe() == d.describe() and old.gains == d.gains and old.gain_db == 3.2
    with pytest.raises(ValueError, match="version 2"):
        StageDecision.from_json(doc | {"version": 2})
    # A reader shows a newer record as stored and says so (status, report, the live view).
    newer = read_decision(doc | {"version": 2})
    assert isinstance(newer, OtherDecision) and newer.to_json()["version"] == 2
    assert "version 2, written by a newer release" in newer.describe()
    other = read_decision({"kind": "from-a-plugin", "version": 3, "x": 1})
    assert isinstance(other, OtherDecision) and other.gain_db is None
    assert other.describe() == "decision of kind from-a-plugin"


class OneStep(Strategy):
    """Measure KP one higher than the start once, then stop; adopt the better S/N."""

    name = "one-step"

    def propose(self, history: History) -> Proposal:
        if history.batches:
            return Proposal(Stop("one step taken"))
        gains = {a: dict(g) for a, g in history.start.gains.items()}
        for g in gains.values():
            g["KP"] += 1.0
        return Proposal(Batch("trial", "one step", f"{history.spec.key}/t1",
                              (Candidate(gains, ""),)))

    def result(self, history: History) -> Measurement:
        m = history.batches[0]
        spec = history.spec
        tried = spec.measurement(m.batch.candidates[0].gains, {a: m.y[a][0] for a in spec.axes})
        return max((history.start, tried), key=lambda x: x.mean_sn())


def test_tune_runs_a_strategy_object_as_it_runs_a_backend_object(tmp_path):
    data = tomllib.loads(analytic_paper_text())
    data["doe2"]["enabled"] = False
    store = tmp_path / "o.sqlite"
    result = tt.tune(data, store=store, strategy=OneStep())
    assert result.complete
    names = [s.name for s in result.stages]
    assert names.count("one step") == 3  # one per Design of Experiment I study (M2, M5, M7)
    with CampaignStore.open(store, readonly=True) as opened:
        assert opened.campaign().config["doe1"]["strategy"] == "object:one-step"
    for row in result.axes.values():
        start = dict(row.initial_gains)
        assert dict(row.final_gains) in (start, start | {"KP": start["KP"] + 1.0})
    with pytest.raises(InputError, match="strategy must be a Strategy object"):
        tt.tune(data, store=tmp_path / "p.sqlite", strategy="random")  # type: ignore[arg-type]
    assert not (tmp_path / "p.sqlite").exists()
    assert tt.resume(store, strategy=OneStep()).complete


def test_build_strategy_validates_with_the_strategy_model():
    s = build_strategy("taguchi", StudyContext(WINDOWS, {"max_stages": 2,
                                                        "options": {"vertex": "off"}}))
    assert (s.max_stages, s.vertex) == (2, "off")
    with pytest.raises(InputError, match="strategy random: unknown option vertex"):
        build_strategy("random", StudyContext(WINDOWS, {"options": {"vertex": "off"}}))
    with pytest.raises(InputError, match="unknown strategy 'sa'") as exc:
        build_strategy("sa", StudyContext(WINDOWS))
    assert exc.value.about == ("strategy",)


def test_a_strategy_registered_the_earlier_way_checks_its_own_keys():
    """``register(name, build)`` without a model: ``build(context)`` reads its own options."""
    from taguchi_tune.campaign.config import effective_section
    from taguchi_tune.tuning.registry import _STRATEGIES, register

    class Fixed(OneStep):
        name = "fixed-legacy"

        def __init__(self, context: StudyContext) -> None:
            if set(context.options.get("options") or {}) - {"step"}:
                raise InputError("strategy fixed-legacy: unknown option(s)")

    register("fixed-legacy", Fixed)
    try:
        assert isinstance(build_strategy("fixed-legacy", StudyContext(
            WINDOWS, {"options": {"step": 1}})), Fixed)
        with pytest.raises(InputError, match="unknown option"):
            build_strategy("fixed-legacy", StudyContext(WINDOWS, {"options": {"stp": 1}}))
        assert strategy_options("fixed-legacy", {"max_stages": 3}) is None
        data = tomllib.loads(analytic_paper_text(**{'strategy = "taguchi"':
                                                    'strategy = "fixed-legacy"'}))
        config = campaign_from_dict(data)
        assert effective_section("doe1", config.doe1)["max_stages"] == 4  # as the file has it
    finally:
        _STRATEGIES._entries.pop("fixed-legacy")
