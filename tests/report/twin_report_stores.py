"""A store of a campaign tuned with the twin strategy, written through the store API.

The axis is a known member of the twin's model family under LinuxCNC's pid (the twin tests'
``twin_stores.TRUE_MODEL``, with sensor noise on the logged feedback), so the twin fitted to
its traces fits. Layout as the engine writes a twin study (docs/twin.md §6): a baseline
stage at every noise level, then one stage per batch whose plan holds the twin's predicted
S/N per candidate and whose decision is the typed ``TwinDecision``; candidate experiments are
keyed ``<batch>/<label>/n<level>``. :func:`add_batch` appends a batch to an existing store
(the live view's test watches it land).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).parent.parent / "twin"))

from twin_stores import CONFIG, TRUE_MODEL, strokes  # noqa: E402

from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest  # noqa: E402
from taguchi_tune.campaign.store import CampaignStore  # noqa: E402
from taguchi_tune.doe.sn import sn_ratio  # noqa: E402
from taguchi_tune.tuning.twin import TwinDecision  # noqa: E402
from taguchi_tune.twin.laws import Law, apply_law  # noqa: E402
from taguchi_tune.twin.simulate import run_lanes  # noqa: E402

TWIN_CONFIG: dict[str, Any] = {**CONFIG, "name": "twin report",
                               "doe1": {"strategy": "twin",
                                        "options": {"budget": 12, "max_fit_moves": 6}}}
BASELINE = {"Pgain": 15.0, "FF1": 0.8}
#: Batch -> candidate label -> (gains, predicted S/N); a label in TRIPPED trips at n2.
BATCHES: list[dict[str, tuple[dict[str, float], float]]] = [
    {"c1": ({"Pgain": 25.0, "FF1": 0.9}, 19.5), "c2": ({"Pgain": 30.0, "FF1": 0.95}, 19.3),
     "c3": ({"Pgain": 60.0, "FF1": 1.1}, 22.0)},
    {"c1": ({"Pgain": 35.0, "FF1": 1.0}, 19.6), "c2": ({"Pgain": 33.0, "FF1": 0.98}, 20.5)},
]
TRIPPED = {(0, "c3")}
HALF_WIDTH = 0.5


def _measure(gains: Sequence[Mapping[str, float]], levels: Sequence[int], seed: int
             ) -> list[tuple[dict[str, np.ndarray], float]]:
    law = Law("linuxcnc_pid")
    sk = strokes()
    res = run_lanes(law, [dict(g) for g in gains], TRUE_MODEL, sk, list(levels), align=1,
                    traces=True)
    assert res.feedback is not None
    rng = np.random.default_rng(seed)
    out = []
    for lane, (g, i) in enumerate(zip(gains, levels, strict=True)):
        cmd = sk[i].command
        fb = res.feedback[lane, : cmd.size] + rng.normal(0.0, 2e-4, cmd.size)
        seen = np.concatenate([[sk[i].fb0], fb[:-1]])
        output = apply_law(law.with_params(**g), cmd, seen, 1e-3,
                           state=[cmd[0], sk[i].fb0, 0, 0, 0, 0, 0, cmd[0] - sk[i].fb0])
        out.append(({"X.command": cmd.copy(), "X.feedback": fb, "X.output": output,
                     "X.velocity": np.diff(fb, prepend=fb[:1]) / 1e-3}, float(res.y[lane])))
    return out


def _run(store: CampaignStore, stage: int, keys: Sequence[str],
         gains: Sequence[Mapping[str, float]], levels: Sequence[int],
         tripped: set[str], seed: int) -> dict[str, float | None]:
    sk = strokes()
    requests = [ExperimentRequest(key=k, axes=("X",), gains={"X": dict(g)},
                                  noise=dict(sk[i].noise))
                for k, g, i in zip(keys, gains, levels, strict=True)]
    records = store.plan_experiments(stage, requests)
    store.claim([r.id for r in records])
    ys: dict[str, float | None] = {}
    for rec, (traces, y) in zip(records, _measure(gains, levels, seed), strict=True):
        trip = rec.key in tripped
        if trip:
            traces["X.output"][traces["X.output"].size // 2:] = 0.0
        store.record(rec.id, ExperimentOutcome(
            status="tripped" if trip else "done", y=None if trip else y, traces=traces,
            message="following error limit" if trip else "",
            metrics={"servo_periods_logged": int(traces["X.command"].size),
                     "motion_s": traces["X.command"].size * 1e-3, "sampler_overruns": 0}))
        ys[rec.key] = None if trip else y
    return ys


def add_batch(path: Path, batch: int, *, decide: bool = True, finish: int | None = None
              ) -> dict[str, float]:
    """Append batch ``batch`` (0-based, :data:`BATCHES`) to the store: its stage and plan,
    its experiments at every noise level (only the first ``finish`` run, the others planned:
    a batch being measured), and (``decide``) its ``TwinDecision``. Returns the measured S/N
    per label (``-inf``: tripped)."""
    cands = BATCHES[batch]
    predicted = {label: sn for label, (_, sn) in cands.items()}
    with CampaignStore.open(path) as store:
        plan = {"strategy": "twin", "round": batch, "predicted_sn": predicted,
                "half_width_db": HALF_WIDTH, "fit": "held-out following-error NRMSE 2.0% "
                "median, 3.0% worst (2 moves) within 25%", "study_name": "DOE-I X"}
        stage = store.add_stage(batch + 1, f"DOE-I X twin {batch + 1}", "trial", plan,
                                study="doe1/X")
        keys, gains, levels = [], [], []
        for label, (g, _) in cands.items():
            for i in range(3):
                keys.append(f"doe1/X/w{batch + 1}/{label}/n{i + 1}")
                gains.append(g)
                levels.append(i)
        tripped = {f"doe1/X/w{batch + 1}/{label}/n2" for b, label in TRIPPED if b == batch}
        if finish is not None:
            requests = [ExperimentRequest(key=k, axes=("X",), gains={"X": dict(g)},
                                          noise=dict(strokes()[i].noise))
                        for k, g, i in zip(keys[finish:], gains[finish:], levels[finish:],
                                           strict=True)]
            keys, gains, levels = keys[:finish], gains[:finish], levels[:finish]
        ys = _run(store, stage, keys, gains, levels, tripped, seed=11 + batch)
        if finish is not None:
            store.plan_experiments(stage, requests)
            return {}
        measured = {}
        for label in cands:
            values = [ys[f"doe1/X/w{batch + 1}/{label}/n{i + 1}"] for i in range(3)]
            measured[label] = (-math.inf if any(v is None for v in values)
                               else float(sn_ratio([float(v) for v in values if v is not None],
                                                   "smaller")))
        if decide:
            doc = TwinDecision(
                batch=batch, fit=plan["fit"], predicted_sn=predicted, measured_sn=measured,
                half_width_db=HALF_WIDTH, confirmed=False, next="refit",
                reason="refit on every trace and tune again").to_dict()
            store.update_stage(stage, decision=doc, status="done")
    return measured


def write_twin_store(folder: Path, batches: int = 2) -> Path:
    """A twin study's store: the baseline and ``batches`` decided batches."""
    path = folder / "twin.sqlite"
    store = CampaignStore.create(path, "twin report", dict(TWIN_CONFIG), "# generated")
    try:
        stage = store.add_stage(0, "DOE-I X initial gains", "baseline",
                                {"gains": {"X": BASELINE}, "study_name": "DOE-I X"},
                                study="doe1/X")
        _run(store, stage, [f"doe1/X/initial/n{i + 1}" for i in range(3)], [BASELINE] * 3,
             [0, 1, 2], set(), seed=5)
        store.update_stage(stage, status="done")
    finally:
        store.close()
    for b in range(batches):
        add_batch(path, b)
    return path
