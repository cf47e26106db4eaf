"""The report model reads what the store holds: checked against the store's own records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from report_stores import EVIL, EVIL_AXIS, EVIL_FACTOR

from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.report import load_report_model


def test_complete_campaign_overview(traced_store: Path) -> None:
    m = load_report_model(traced_store)
    with CampaignStore.open(traced_store, readonly=True) as store:
        records = store.experiments()
        summary = store.campaign().summary
        stages = store.stages()
    # The plant is what the backend says it drives (its describe()), not a guess.
    assert m.complete and m.backend == "analytic" and m.plant.startswith("closed-form")
    assert m.axes == ("M1", "M2", "M3", "M4", "M5", "M6", "M7", "M8")
    assert m.machine_runs == len(records)
    assert m.experiments == sum(len(r.request.axes) for r in records)
    assert m.noise == {"feedrate": (1350.0, 4000.0, 6800.0),
                       "feedrate_m_per_min": (0.6, 1.2, 2.4)}
    assert m.arrays == ("L9(3^4)",)
    assert [r.axis for r in m.axis_results] == list(summary["axes"])
    assert m.paper == {"sn_increase_db": 8.5, "mean_reduction_pct": 61.4}
    # The paper's Fig. 14, as published: M4 gained most (12.0 dB, 75.7 %).
    assert m.paper_axes["M4"] == {"sn_increase_db": 12.0, "mean_reduction_pct": 75.7}
    # Every stage appears once: tuning stages, their confirmations, or a measurement.
    shown = {s.name for s in m.stages} | {s.confirmation.name for s in m.stages
                                          if s.confirmation} | {v.name for v in m.measurements}
    assert shown == {s.name for s in stages}
    assert m.stopped_in is None and m.next_step is None


def test_run_rows_are_the_stored_measurements(traced_store: Path) -> None:
    m = load_report_model(traced_store)
    with CampaignStore.open(traced_store, readonly=True) as store:
        ids = {s.index: s.id for s in store.stages()}
        records = {(r.stage_id, *r.key.rsplit("/", 2)[-2:]): r for r in store.experiments()}
    for stage in m.stages:
        for axis in stage.axes:
            for row in stage.runs[axis]:
                for j, (y, status) in enumerate(zip(row.y, row.status, strict=True)):
                    # The engine's keys name the row and the noise level (StudyStage.requests).
                    rec = records[(ids[stage.index], f"r{row.run}", f"n{j + 1}")]
                    assert status == rec.status
                    expected = None
                    if rec.status == "done":
                        expected = (rec.y_axes or {}).get(axis, rec.y)
                    assert y == expected
                    assert row.values == rec.request.gains[axis]


def test_preferred_levels_maximise_the_sn_response(traced_store: Path) -> None:
    # The invariant of the Taguchi choice: the preferred level has the highest mean S/N.
    m = load_report_model(traced_store)
    for stage in m.stages:
        assert stage.analysis is not None
        for axis, prefs in stage.preferred.items():
            table = stage.analysis[axis]["response_table"]["sn"]
            for factor, level in prefs.items():
                assert level == int(np.argmax(table[factor])) + 1


def test_traces_are_loaded_for_measurements(traced_store: Path, plain_store: Path) -> None:
    traced = load_report_model(traced_store)
    for mv in traced.measurements:
        assert len(mv.traces) == len(mv.noise_levels) == 3
        assert all(f"{a}.position_error" in t.arrays for t in mv.traces for a in mv.axes)
    plain = load_report_model(plain_store)
    assert all(not mv.traces for mv in plain.measurements)
    assert all(not s.best_run_traces for s in plain.stages)


def test_unfinished_campaign(unfinished_store: Path) -> None:
    m = load_report_model(unfinished_store)
    with CampaignStore.open(unfinished_store, readonly=True) as store:
        counts = store.counts()
    assert not m.complete and m.axis_results == ()
    assert m.name == f"Rig {EVIL} & co"
    assert m.stopped_in is not None and m.next_step is not None
    assert "resume" in m.next_step
    assert len(m.problems) == counts["failed"] + counts["tripped"] > 0
    assert any(EVIL in p.message for p in m.problems)
    assert m.counts["pending"] > 0


def test_handmade_store_from_another_tool(handmade_store: Path) -> None:
    m = load_report_model(handmade_store)
    assert m.backend == "external" and m.axes == (EVIL_AXIS,)
    (stage,) = m.stages
    assert stage.study == f"Stage {EVIL}"
    assert EVIL_FACTOR in stage.windows[EVIL_AXIS]
    assert [r.status for r in stage.runs[EVIL_AXIS]][2] == ("done", "failed")
    assert stage.decision is None and stage.confirmation is None
    assert len(m.problems) == 1
