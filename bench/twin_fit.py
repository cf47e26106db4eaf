"""The twin's fit quality and cost: held-out NRMSE of following error, fit + pre-tune sweep time.

Two kinds of store, made here unless given:

* the simulator: the packaged paper campaign's Design of Experiment I on M2, M5 and M7 (unit
  variation on), cut to ``--stages`` stages, with ``[backend] servo_traces = true`` (the
  twin reads only what a real backend logs: command, encoder feedback, DAC word);
* LinuxCNC: ``examples/linuxcnc/campaign.toml`` run on a real HAL (``--linuxcnc-store`` reuses
  a store of it; ``--no-linuxcnc`` skips it).

For every axis: the fit (:func:`taguchi_tune.fit_twin`), its NRMSE on the held-out moves, and
a pre-tune sweep of ``--sweep`` random gain sets around the campaign's first windows at every
noise level (``Twin.sweep``), timed on one core; then the strategy's pre-tune: the residual at
the baseline's gains carried both ways (``Twin.with_residual``) and the same sweep through it,
on one thread and on every core (``threads``: numba's thread count), with the ratio and a check
that both give the same result bit for bit.
Targets (docs/twin.md): NRMSE <= 10 % on held-out moves; fit + sweep of >= 1000 gain sets <=
15 s per axis.

Usage: ``python bench/twin_fit.py --json [--figures DIR]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: BLAS under scipy too
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "linuxcnc"


def simulator_store(folder: Path, stages: int) -> Path:
    """Run the paper campaign's DOE I (``stages`` stages) with servo-period traces."""
    from taguchi_tune.campaign.session import start_campaign

    text = (resources.files("taguchi_tune.campaign") / "data" / "eclipse_paper.toml").read_text()
    for old, new in (("unit_variation = true", "unit_variation = true\nservo_traces = true"),
                     ("max_stages = 4", f"max_stages = {stages}"),
                     ("[doe2]\nenabled = true", "[doe2]\nenabled = false")):
        assert old in text, old
        text = text.replace(old, new, 1)
    campaign = folder / "sim.toml"
    campaign.write_text(text)
    store = folder / "sim.sqlite"
    start_campaign(campaign, store)
    return store


def linuxcnc_store(folder: Path) -> Path:
    """Run the LinuxCNC example campaign (a real HAL) in ``folder``."""
    from taguchi_tune.campaign.session import start_campaign

    for name in ("axis.hal", "campaign.toml"):
        (folder / name).write_text((EXAMPLES / name).read_text())
    store = folder / "lcnc.sqlite"
    start_campaign(folder / "campaign.toml", store)
    return store


def _random_gains(store: Path, axis: str, n: int, seed: int = 0) -> list[dict[str, float]]:
    """Gain sets drawn uniformly around the campaign's first windows for ``axis`` (the window
    widened by its span on each side, inside the factor bounds): a pre-tune region."""
    from taguchi_tune.campaign.store import CampaignStore

    with CampaignStore.open(store, readonly=True) as s:
        config = s.campaign().config
    windows: dict[str, list[float]] = (config.get("axes", {}).get(axis) or {}).get(
        "windows") or {}
    for group in (config.get("groups") or {}).values():
        if axis in group.get("axes", []):
            windows = group["windows"]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        g = {}
        for name, f in config["factors"].items():
            lo, hi = f["bounds"]
            w = windows[name]
            span = max(w) - min(w)
            g[name] = float(rng.uniform(max(lo, min(w) - span), min(hi, max(w) + span)))
        out.append(g)
    return out


def bench_axis(store: Path, axis: str, n_sweep: int, figures: Path | None) -> dict[str, Any]:
    from taguchi_tune import fit_twin
    from taguchi_tune.twin.figure import twin_figure
    from taguchi_tune.twin.traces import read_traces

    t0 = time.perf_counter()
    twin = fit_twin(store, axis)
    fit_s = time.perf_counter() - t0
    gains = _random_gains(store, axis, n_sweep)
    t1 = time.perf_counter()
    sweep = twin.sweep(gains, threads=1)
    sweep_s = time.perf_counter() - t1
    # The strategy's pre-tune: the residual at one measured gain set (the baseline's here;
    # the strategy takes the best so far), then the sweep through it, carried both ways
    # (two kernels a lane), timed in wall and CPU seconds.
    moves = read_traces(store, axis).moves
    t2, c2 = time.perf_counter(), time.process_time()
    done = twin.with_residual(moves, moves[0].gains, carry="both")
    residual_s, residual_cpu = time.perf_counter() - t2, time.process_time() - c2
    t3, c3 = time.perf_counter(), time.process_time()
    one = done.sweep(gains, threads=1)
    pretune_s, pretune_cpu = time.perf_counter() - t3, time.process_time() - c3
    from taguchi_tune.plant._lanes import max_threads

    t4 = time.perf_counter()
    every = done.sweep(gains)
    threaded_s = time.perf_counter() - t4
    same = all(np.array_equal(getattr(one, k), getattr(every, k), equal_nan=True)
               for k in ("y", "max_following_error", "rms_following_error", "tripped", "sn"))
    q = twin.quality
    y_err, y_rank = _y_errors(store, axis, twin)
    doc: dict[str, Any] = {
        "axis": axis, "ok": q.ok, "reason": q.reason, "law": twin.law.name,
        "mode": twin.model.mode, "structures": [list(s) for s in q.structures],
        "nrmse_median_held_out": q.nrmse_median, "nrmse_max_held_out": q.nrmse_max,
        "held_out_moves": len(q.held_out), "fitted_moves": len(q.moves) - len(q.held_out),
        "law_check": q.law_check, "fit_s": fit_s, "sweep_gain_sets": n_sweep,
        "y_twin_over_measured_minus_1_median": float(np.median(y_err)),
        "y_twin_over_measured_minus_1_max_abs": float(np.max(np.abs(y_err))),
        "y_rank_correlation_held_out": y_rank,
        "sweep_lanes": n_sweep * len(twin.strokes), "sweep_s": sweep_s,
        "fit_plus_sweep_s": fit_s + sweep_s,
        "residual_s": residual_s, "residual_cpu_s": residual_cpu,
        "pretune_sweep_s": pretune_s, "pretune_sweep_cpu_s": pretune_cpu,
        "fit_residual_pretune_s": fit_s + residual_s + pretune_s,
        "pretune_threads": max_threads(), "pretune_threaded_s": threaded_s,
        "pretune_threaded_speedup": pretune_s / threaded_s,
        "pretune_threaded_identical": same,
        "sweep_tripped_fraction": float(np.mean(sweep.tripped.any(axis=1))),
        "parameters": {p["name"]: [p["value"], p["unit"]] for p in twin.parameters()
                       if p["fitted"] or p["value"] != 0.0},
    }
    if figures is not None:
        path = figures / f"twin_{store.stem}_{axis}.png"
        twin_figure(twin, read_traces(store, axis), path)
        doc["figure"] = str(path)
    return doc


def _y_errors(store: Path, axis: str, twin: Any) -> tuple[np.ndarray, float]:
    """On every held-out move: the twin's index y over the measured one, minus 1; and the
    Spearman rank correlation of the two (does the twin order gain sets as the axis does?)."""
    from scipy.stats import spearmanr

    from taguchi_tune.campaign.store import CampaignStore

    held = {m.key for m in twin.quality.held_out}
    with CampaignStore.open(store, readonly=True) as s:
        records = [r for r in s.experiments() if r.key in held]
    measured = np.array([r.y for r in records])
    predicted = np.array([twin.simulate(r.request.gains[axis], r.request.noise).y
                          for r in records])
    return predicted / measured - 1.0, float(spearmanr(predicted, measured).statistic)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--stages", type=int, default=2, help="DOE I stages on the simulator")
    parser.add_argument("--sweep", type=int, default=1000, help="gain sets in the sweep")
    parser.add_argument("--sim-store", type=Path, help="reuse a simulator store")
    parser.add_argument("--linuxcnc-store", type=Path, help="reuse a LinuxCNC example store")
    parser.add_argument("--no-linuxcnc", action="store_true", help="skip LinuxCNC")
    parser.add_argument("--figures", type=Path, help="write the overlay figures here")
    args = parser.parse_args()
    from taguchi_tune.twin import fit_twin  # noqa: F401  (compile the kernel before timing)

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        sim = args.sim_store or simulator_store(folder, args.stages)
        sim_campaign_s = time.perf_counter() - t0
        _warm(sim)
        axes = [bench_axis(sim, a, args.sweep, args.figures) for a in ("M2", "M5", "M7")]
        doc: dict[str, Any] = {"simulator": {"store_s": sim_campaign_s, "axes": axes}}
        if not args.no_linuxcnc:
            t0 = time.perf_counter()
            lc = args.linuxcnc_store or linuxcnc_store(folder)
            doc["linuxcnc"] = {"store_s": time.perf_counter() - t0,
                               "axes": [bench_axis(lc, "X", args.sweep, args.figures)]}
    doc["cpu_count"] = os.cpu_count()
    doc["load_average"] = os.getloadavg()
    if args.json:
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for name in ("simulator", "linuxcnc"):
            for a in doc.get(name, {}).get("axes", []):
                print(f"{name} {a['axis']}: NRMSE held-out {a['nrmse_median_held_out']:.1%} "
                      f"median, {a['nrmse_max_held_out']:.1%} worst; fit {a['fit_s']:.1f} s + "
                      f"sweep {a['sweep_gain_sets']} sets {a['sweep_s']:.1f} s; {a['reason']}")
    return 0


def _warm(store: Path) -> None:
    """Compile (or load from numba's cache) the kernel outside the timings."""
    from taguchi_tune.twin.laws import Law
    from taguchi_tune.twin.model import TwinModel
    from taguchi_tune.twin.simulate import Stroke, run_lanes

    s = Stroke({}, np.linspace(0.0, 1.0, 20), 0.0, 1e-3, 5)
    for law in (Law("mmc"), Law("linuxcnc_pid"), Law("pidf")):
        run_lanes(law, [{}], TwinModel(), [s], [0], align=0, traces=True)


if __name__ == "__main__":
    raise SystemExit(main())
