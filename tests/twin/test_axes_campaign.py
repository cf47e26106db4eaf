"""A Design-of-Experiment-II campaign tuned by the twin on the built-in Eclipse, as a user runs
it (docs/twin.md §7): ``taguchi-tune run`` with ``[doe2] strategy = "twin"``.

The checks: the simulator logs every axis's servo-period traces on the machine path, the study
runs joint twin batches (each axis's own candidate in every machine run), the budget holds,
every batch's decision speaks for the eight axes, the summary names why each axis was held,
and the campaign's store, status and summary read as for any other strategy.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from paper_campaign import paper_campaign_text

from taguchi_tune.campaign.store import CampaignStore

BUDGET = 6


def _campaign(tmp_path: Path) -> Path:
    text = paper_campaign_text()
    head = text[:text.index("[doe1]")]
    path = tmp_path / "doe2-twin.toml"
    path.write_text(head + f"""
[doe1]
enabled = false
noise = {{ feedrate = [1350, 4000, 6800] }}

[doe2]
enabled = true
mode = "per-axis"
noise = {{ feedrate_m_per_min = [0.6, 1.2, 2.4] }}
strategy = "twin"

[doe2.options]
budget = {BUDGET}
samples = 40
""")
    return path


def test_design_of_experiment_ii_runs_on_a_twin_per_axis(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path)
    store = tmp_path / "c.sqlite"
    proc = subprocess.run([sys.executable, "-m", "taguchi_tune", "run", str(campaign),
                           "--store", str(store)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    with CampaignStore.open(store, readonly=True) as s:
        stages = [st for st in s.stages() if st.name.startswith("DOE-II paper")]
        experiments = s.experiments()
        twin = [st for st in stages if isinstance(st.plan, dict)
                and st.plan.get("strategy") == "twin-axes"]
        assert twin, [st.name for st in stages]
        first = twin[0].plan
        axes = first["axes"]
        assert len(axes) == 8
        assert all("held" in p or p["plan"].get("strategy") == "twin" for p in axes.values())
        ids = {st.id for st in twin}
        mine = [e for e in experiments if e.stage_id in ids]
        assert 0 < len(mine) <= BUDGET
        traces = s.traces(mine[0].id)
        assert traces is not None
        for axis in axes:
            cmd, fb = traces[f"{axis}.command"], traces[f"{axis}.feedback"]
            assert cmd.shape == fb.shape and cmd.size > 1000
            assert np.isfinite(traces[f"{axis}.output"]).all()
        decided = [st.decision for st in twin if st.decision]
        assert decided and decided[0]["kind"] == "twin-axes-batch"
        assert set(decided[0]["axes"]) == set(axes)
        # Every axis's record speaks of the study's budget, not of its own share of it.
        reasons = [str(r.get("reason", "")) for d in decided for r in d["axes"].values()]
        assert not [r for r in reasons if "experiments spent" in r], reasons
        assert any("machine runs spent" in r for r in reasons), reasons
    status = subprocess.run([sys.executable, "-m", "taguchi_tune", "status", str(store),
                             "--json"], capture_output=True, text=True, timeout=300)
    assert status.returncode == 0, status.stderr[-2000:]
    doc = json.loads(status.stdout)
    assert "Traceback" not in status.stderr and doc
    # The twin of one axis of the machine runs: its moves on the machine path, not mixed
    # with single-axis ones; without --machine-runs the one line says where they are.
    from taguchi_tune.twin.traces import read_traces

    traces = read_traces(store, "M3", runs="machine")
    assert len(traces.moves) == len([e for e in experiments if e.request.mode == "machine"
                                     and e.status in ("done", "tripped")])
    assert {m.noise["feedrate_m_per_min"] for m in traces.moves} == {0.6, 1.2, 2.4}
    bad = subprocess.run([sys.executable, "-m", "taguchi_tune", "twin", str(store), "--axis",
                          "M3"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "--machine-runs" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    # The report's Twin section: a part per axis, its own candidates of every joint batch,
    # predicted and measured as the batch's plan and decision hold them.
    from taguchi_tune.report import write_report
    from taguchi_tune.report.twin import load_twin_views

    views = {v.axis: v for v in load_twin_views(store)}
    assert set(views) == set(axes) and all(v.runs == "machine" for v in views.values())
    first_stage = twin[0]
    record = first_stage.decision
    for axis, part in axes.items():
        v = views[axis]
        assert v.study.endswith(f" {axis}") and v.study.startswith("DOE-II")
        if "held" in part:
            assert any("held at its best measured gains" in b[1] for b in v.batches)
            continue
        mine = [c for c in v.candidates if c.batch == 1]
        assert [c.label for c in mine] == part["labels"]
        rows = [e for e in experiments if e.stage_id == first_stage.id]
        for r, c in enumerate(mine):
            assert c.predicted_sn == pytest.approx(part["plan"]["predicted_sn"][c.label])
            joint = [e for e in rows if e.key.split("/")[-2] == f"c{r + 1}"]
            assert c.gains == joint[0].request.gains[axis]
            if record and axis in record["axes"]:
                # The measured S/N recomputed from the stored y of the axis.
                y = np.array([e.y_axes[axis] for e in joint])
                assert c.measured_sn == pytest.approx(-10 * np.log10(np.mean(y * y)))
    html = write_report(store, tmp_path / "r.html").read_text(encoding="utf-8")
    assert html.count("predicted against measured S/N of every candidate") >= len(
        [a for a, p in axes.items() if "held" not in p])
    assert "--machine-runs" in html
