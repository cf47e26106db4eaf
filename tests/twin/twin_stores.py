"""Stores of twin-generated traces, written the way the LinuxCNC backend writes them.

The axis is a known member of the twin's model family under LinuxCNC's pid: a fit must find
its parameters again (docs/twin.md §4). Sensor noise is added to the logged feedback and the
logged output is the law replayed on it, as a real pid would have computed from a noisy
encoder, so the law check still holds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.control.trajectory import stroke_up_down
from taguchi_tune.twin.laws import Law, apply_law
from taguchi_tune.twin.model import TwinModel
from taguchi_tune.twin.simulate import Stroke, run_lanes

TRUE_MODEL = TwinModel(gain=0.95, offset=0.02, tau1=0.012, tau2=0.002, deadband=0.15,
                       delay=0.3)
FEEDRATES = (1500.0, 3000.0, 6000.0)  # mm/min
GAINS = [{"Pgain": p, "FF1": f} for p in (15.0, 25.0, 35.0) for f in (0.8, 0.9, 1.0)]
CONFIG: dict[str, Any] = {
    "name": "twin test", "seed": 1,
    "backend": {"kind": "linuxcnc", "mode": "own", "position_unit": "mm",
                "axes": {"X": {"pid": "pid.x", "stroke": 5.0}}},
    "factors": {"Pgain": {"bounds": [1.0, 80.0]}, "FF1": {"bounds": [0.0, 1.2]}},
    "safety": {"following_error_limit": 2.0},
}


def strokes() -> list[Stroke]:
    """The commanded moves, one per feedrate (mm, 1 ms)."""
    out = []
    for f in FEEDRATES:
        traj = stroke_up_down(f / 60.0, 5.0, accel_counts_s2=1000.0, dwell_s=0.05,
                              start_counts=2.0)
        out.append(Stroke({"feedrate": f}, traj.command, 2.0, 1e-3, 50))
    return out


def write_store(path: Path, *, model: TwinModel = TRUE_MODEL, noise_mm: float = 2e-4,
                edit: Callable[[str, dict[str, np.ndarray]], None] | None = None,
                config: Mapping[str, Any] | None = None,
                tripped: frozenset[str] = frozenset(), n_sub: int = 4) -> Path:
    """A finished store of 27 experiments (9 gain sets x 3 feedrates) on ``model`` (simulated
    with ``n_sub`` sub-steps a period); the keys in ``tripped`` are recorded tripped, their
    output cut to 0 halfway (the drive disabled)."""
    law = Law("linuxcnc_pid")
    sk = strokes()
    lanes = [(g, i) for g in GAINS for i in range(len(sk))]
    res = run_lanes(law, [g for g, _ in lanes], model, sk, [i for _, i in lanes], align=1,
                    traces=True, n_sub=n_sub)
    assert res.feedback is not None
    rng = np.random.default_rng(5)
    store = CampaignStore.create(path, "twin test", dict(config or CONFIG), "# generated")
    try:
        stage = store.add_stage(0, "DOE-I X stage 1", "doe1", {})
        requests = [ExperimentRequest(key=f"doe1/X/s1/r{j // 3 + 1}/n{i + 1}", axes=("X",),
                                      gains={"X": dict(g)}, noise=dict(sk[i].noise))
                    for j, (g, i) in enumerate(lanes)]
        records = store.plan_experiments(stage, requests)
        store.claim([r.id for r in records])
        for lane, (rec, (g, i)) in enumerate(zip(records, lanes, strict=True)):
            cmd = sk[i].command
            fb = res.feedback[lane, : cmd.size] + rng.normal(0.0, noise_mm, cmd.size)
            seen = np.concatenate([[sk[i].fb0], fb[:-1]])
            out = apply_law(law.with_params(**g), cmd, seen, 1e-3,
                            state=[cmd[0], sk[i].fb0, 0, 0, 0, 0, 0, cmd[0] - sk[i].fb0])
            traces = {"X.command": cmd.copy(), "X.feedback": fb, "X.output": out,
                      "X.velocity": np.diff(fb, prepend=fb[:1]) / 1e-3}
            if edit is not None:
                edit(rec.key, traces)
            trip = rec.key in tripped
            if trip:
                out[out.size // 2:] = 0.0
            store.record(rec.id, ExperimentOutcome(
                status="tripped" if trip else "done", y=None if trip else float(res.y[lane]),
                traces=traces,
                metrics={"servo_periods_logged": int(cmd.size),
                         "motion_s": cmd.size * 1e-3, "sampler_overruns": 0}))
    finally:
        store.close()
    return path
