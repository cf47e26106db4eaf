"""The twin's kernel, bit for bit, against stored outputs of the scalar kernel it replaced.

``tests/data/twin_kernel_reference.json`` holds, for every lane of the cases below, a 64-bit
digest of each output of :func:`taguchi_tune.twin.simulate.run_lanes` (max |e|, RMS e, y,
tripped, periods run, and the traced feedback and law output). It was written by the scalar
kernel of commit 01d6e3d (one lane at a time, before the lane-blocked layout of docs/twin.md
§3) with ``python tests/twin/test_kernel_reference.py --write``; regenerating it with the
kernel under test would make these tests pass trivially, so it is only rewritten when the
model changes on purpose. The inputs are built from arithmetic alone (no numpy ``sin`` or
``exp``, whose vector loops round differently on CPUs with AVX-512), so every CPU feeds the
kernel the same bits.

The cases cover each law with its limits on and off (pid.c's ``maxoutput``, ``maxerrorI``,
dead band, previous-target error; the MMC filter's rounding and shift; the PIDF's filter), each
model mode with its switches (dead band before and after the lags, one or two lags, speed-loop
limit, Coulomb and viscous friction, load, output limit, fractional delay, resonance,
quantisation, a position-periodic disturbance), modes mixed in one call, residual and input
disturbance tables, an integrator preload, both alignments, one and four sub-steps, strokes of
different lengths, and gain sets that saturate, trip on the following-error limit or diverge.
``bench/twin_kernel.py`` times the kernel against that scalar kernel (kept there) and checks
the two bit for bit in the same run.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from taguchi_tune.twin.laws import Law
from taguchi_tune.twin.model import TwinModel
from taguchi_tune.twin.simulate import LaneResults, Stroke, run_lanes

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "twin_kernel_reference.json"


def _profile(v: float, a: float, dist: float, ts: float, dwell: int) -> np.ndarray:
    """A trapezoidal move out and back (arithmetic only), ``dwell`` periods at each end."""
    t_acc = v / a
    d_acc = 0.5 * a * t_acc * t_acc
    t_cruise = max(dist - 2.0 * d_acc, 0.0) / v
    n = int((2.0 * t_acc + t_cruise) / ts) + 1
    out = np.empty(n)
    for k in range(n):
        t = k * ts
        if t < t_acc:
            out[k] = 0.5 * a * t * t
        elif t < t_acc + t_cruise:
            out[k] = d_acc + v * (t - t_acc)
        else:
            r = max(2.0 * t_acc + t_cruise - t, 0.0)
            out[k] = dist - 0.5 * a * r * r
    there = np.full(dwell, out[-1])
    return np.concatenate([np.zeros(dwell), out, there, out[::-1], np.zeros(dwell)])


def _strokes(scale: float, ts: float, log_every: int, fb0: float = 0.0) -> list[Stroke]:
    return [Stroke({"feedrate": f}, _profile(f * scale, 20.0 * f * scale, 8.0 * scale, ts, 30)
                   + fb0, fb0, ts, log_every) for f in (10.0, 40.0, 80.0)]


def _pid_gains(rng: np.random.Generator, n: int) -> list[dict[str, float]]:
    out = []
    for i in range(n):
        g = {"Pgain": float(np.exp(rng.uniform(np.log(5.0), np.log(3000.0)))),
             "Igain": float(rng.choice([0.0, rng.uniform(0.0, 3000.0)])),
             "Dgain": float(rng.choice([0.0, 0.0, rng.uniform(0.0, 2.0)])),
             "FF1": float(rng.uniform(0.0, 1.2)),
             "FF2": float(rng.choice([0.0, rng.uniform(0.0, 0.01)]))}
        if i % 3 == 0:
            g["maxoutput"] = float(rng.uniform(20.0, 200.0))
        if i % 4 == 1:
            g["maxerrorI"] = float(rng.uniform(0.001, 0.05))
        if i % 5 == 2:
            g["deadband"] = float(rng.uniform(0.0, 0.002))
        if i % 6 == 3:
            g.update(maxerror=0.2, maxerrorD=50.0, maxcmdD=80.0, maxcmdDD=3000.0,
                     maxcmdDDD=1e6, FF0=0.01, FF3=1e-5, bias=0.05)
        if i % 2 == 0:
            g["error_previous_target"] = 0.0
        out.append(g)
    return out


def _mmc_gains(rng: np.random.Generator, n: int) -> list[dict[str, float]]:
    out = []
    for i in range(n):
        g = {"KP": float(np.exp(rng.uniform(np.log(20.0), np.log(1500.0)))),
             "KI": float(rng.choice([0.0, rng.uniform(0.0, 30.0)])),
             "KL": float(rng.choice([0.0, rng.uniform(0.0, 20000.0)])),
             "KF": float(rng.uniform(0.0, 2500.0)),
             "KD": float(rng.choice([0.0, 0.0, rng.uniform(0.0, 800.0)]))}
        if i % 4 == 1:
            g["dac_round"] = 0.0
        if i % 5 == 2:
            g["shift"] = 3.0
        out.append(g)
    return out


def _pidf_gains(rng: np.random.Generator, n: int) -> list[dict[str, float]]:
    out = []
    for i in range(n):
        g = {"Kp": float(np.exp(rng.uniform(np.log(5.0), np.log(2000.0)))),
             "Ki": float(rng.choice([0.0, rng.uniform(0.0, 5000.0)])),
             "Kd": float(rng.choice([0.0, rng.uniform(0.0, 3.0)])),
             "Tf": float(rng.uniform(0.0, 0.01)),
             "Kff": float(rng.uniform(0.0, 1.2))}
        if i % 3 == 0:
            g["umax"] = float(rng.uniform(10.0, 300.0))
        out.append(g)
    return out


def _ripple(rng: np.random.Generator, harmonics: int, amp: float) -> tuple[float, ...]:
    return tuple(float(c) for c in rng.uniform(-amp, amp, 4 * harmonics))


def _velocity_models(rng: np.random.Generator, n: int) -> list[TwinModel]:
    out = []
    for i in range(n):
        m = TwinModel(
            "velocity", gain=float(rng.uniform(0.5, 2.0)), offset=float(rng.uniform(-0.01, 0.01)),
            tau1=float(rng.choice([0.0, rng.uniform(0.001, 0.02)])),
            tau2=float(rng.choice([0.0, 0.0, rng.uniform(0.0005, 0.005)])),
            deadband=float(rng.choice([0.0, rng.uniform(0.0, 0.3)])),
            out_max=float(rng.choice([0.0, 0.0, rng.uniform(30.0, 300.0)])),
            res_hz=float(rng.choice([0.0, 0.0, rng.uniform(20.0, 120.0)])),
            res_zeta=float(rng.uniform(0.02, 0.5)),
            quantum=float(rng.choice([0.0, 0.001, 0.0005])),
            delay=float(rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)])),
            deadband_after=float(i % 2))
        if i % 3 == 0:
            m = m.with_ripple(float(rng.uniform(2.0, 6.0)), _ripple(rng, 1 + i % 3, 0.2))
        out.append(m)
    return out


def _speed_pi_models(rng: np.random.Generator, n: int) -> list[TwinModel]:
    out = []
    for i in range(n):
        m = TwinModel(
            "speed_pi", gain=float(rng.uniform(10.0, 30.0)), offset=float(rng.uniform(-5, 5)),
            tau1=float(rng.choice([0.0, rng.uniform(0.0005, 0.004)])),
            deadband=float(rng.choice([0.0, rng.uniform(0.0, 2.0)])),
            kpv=float(rng.uniform(300.0, 2000.0)), kiv=float(rng.uniform(0.0, 60000.0)),
            accel_max=float(rng.choice([0.0, rng.uniform(2e5, 2e6)])),
            coulomb=float(rng.choice([0.0, rng.uniform(0.0, 3000.0)])),
            viscous=float(rng.uniform(0.0, 5.0)),
            out_max=float(rng.choice([0.0, 0.0, rng.uniform(200.0, 3000.0)])),
            res_hz=float(rng.choice([0.0, 0.0, rng.uniform(20.0, 120.0)])),
            res_zeta=float(rng.uniform(0.02, 0.5)), quantum=float(rng.choice([0.0, 1.0])),
            delay=float(rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)])),
            load=float(rng.choice([0.0, rng.uniform(-2000.0, 2000.0)])))
        if i % 2 == 0:
            m = m.with_ripple(float(rng.uniform(500.0, 3000.0)), _ripple(rng, 1 + i % 4, 4e3))
        out.append(m)
    return out


def _torque_models(rng: np.random.Generator, n: int) -> list[TwinModel]:
    return [TwinModel(
        "torque", gain=float(rng.uniform(200.0, 2000.0)), offset=float(rng.uniform(-1, 1)),
        tau1=float(rng.choice([0.0, rng.uniform(0.0002, 0.002)])),
        accel_max=float(rng.choice([0.0, rng.uniform(500.0, 5000.0)])),
        coulomb=float(rng.choice([0.0, rng.uniform(0.0, 20.0)])),
        viscous=float(rng.uniform(0.0, 20.0)),
        out_max=float(rng.choice([0.0, rng.uniform(2.0, 20.0)])),
        res_hz=float(rng.choice([0.0, rng.uniform(30.0, 200.0)])),
        res_zeta=float(rng.uniform(0.05, 0.5)),
        quantum=float(rng.choice([0.0, 0.001])), delay=float(rng.uniform(0.0, 1.0)),
        load=float(rng.uniform(-5.0, 5.0))).with_ripple(
            float(rng.uniform(2.0, 6.0)), _ripple(rng, 1 + i % 2, 3.0)) if i % 2 else
        TwinModel("torque", gain=float(rng.uniform(200.0, 2000.0)),
                  viscous=float(rng.uniform(0.0, 20.0)), delay=float(rng.uniform(0.0, 1.0)))
        for i in range(n)]


def _tables(rng: np.random.Generator, strokes: list[Stroke], amp: float) -> list[np.ndarray]:
    """One table per stroke, some shorter than the stroke (none after their end)."""
    return [rng.uniform(-amp, amp, s.command.size - (0 if i else s.command.size // 3))
            for i, s in enumerate(strokes)]


def cases() -> dict[str, dict[str, Any]]:
    """Every case's ``run_lanes`` arguments (law, lanes, models, strokes and options)."""
    rng = np.random.default_rng(20261224)
    mm = _strokes(1.0, 1e-3, 50, fb0=0.25)
    counts = _strokes(100.0, 1e-3, 50)
    out: dict[str, dict[str, Any]] = {}
    n = 36
    out["pid_velocity"] = dict(
        law=Law("linuxcnc_pid"), gains=_pid_gains(rng, n), models=_velocity_models(rng, n),
        strokes=mm, align=1, fe_limit=1.0, n_sub=1, traces=True)
    out["pid_velocity_sub4"] = dict(
        law=Law("linuxcnc_pid", {"error_previous_target": 0.0}), gains=_pid_gains(rng, n),
        models=_velocity_models(rng, n), strokes=mm, align=0, fe_limit=50.0, n_sub=4,
        traces=False, integ0=list(rng.uniform(-0.01, 0.01, n)),
        residual=_tables(rng, mm, 0.002), disturbance=_tables(rng, mm, 0.05))
    out["mmc_speed_pi"] = dict(
        law=Law("mmc"), gains=_mmc_gains(rng, n), models=_speed_pi_models(rng, n),
        strokes=counts, align=0, fe_limit=400.0, n_sub=4, traces=True,
        disturbance=_tables(rng, counts, 2e3))
    out["mmc_speed_pi_residual"] = dict(
        law=Law("mmc", {"KD": 10.0}), gains=_mmc_gains(rng, n),
        models=_speed_pi_models(rng, n), strokes=counts, align=1, fe_limit=0.0, n_sub=2,
        traces=True, residual=_tables(rng, counts, 3.0), integ0=list(rng.uniform(-50, 50, n)))
    out["pidf_torque"] = dict(
        law=Law("pidf"), gains=_pidf_gains(rng, n), models=_torque_models(rng, n),
        strokes=mm, align=1, fe_limit=2.0, n_sub=4, traces=True)
    mixed = _velocity_models(rng, 12) + _torque_models(rng, 12) + _velocity_models(rng, 12)
    order = rng.permutation(len(mixed))
    out["pidf_mixed_modes"] = dict(
        law=Law("pidf", {"Tf": 0.002}), gains=_pidf_gains(rng, len(mixed)),
        models=[mixed[i] for i in order], strokes=mm, align=0, fe_limit=5.0, n_sub=3,
        traces=True, disturbance=_tables(rng, mm, 0.02))
    # No limit, unstable gains: lanes that overflow to inf and NaN trip as not finite (the
    # scalar kernel floored a NaN feedback to a finite number, so no quantisation here).
    wild = [replace(m, quantum=0.0, out_max=0.0) for m in _velocity_models(rng, n)]
    gains = _pid_gains(rng, n)
    for g in gains[1::3]:
        g["Pgain"] = 2e4
    out["pid_diverging"] = dict(
        law=Law("linuxcnc_pid"), gains=gains, models=wild, strokes=mm, align=0, fe_limit=0.0,
        n_sub=2, traces=True)
    one = _velocity_models(rng, 1)[0]
    out["pid_one_model_many_gains"] = dict(
        law=Law("linuxcnc_pid", {"maxoutput": 150.0}), gains=_pid_gains(rng, 3 * n),
        models=one, strokes=mm, align=1, fe_limit=0.5, n_sub=1, traces=False)
    return out


def run_case(case: dict[str, Any], threads: int = 1) -> LaneResults:
    """Each gain set on each stroke in turn (lane ``i`` on stroke ``i % 3``)."""
    gains = case["gains"]
    models = case["models"]
    strokes = case["strokes"]
    return run_lanes(
        case["law"], gains, models, strokes, [i % len(strokes) for i in range(len(gains))],
        align=case["align"], fe_limit=case["fe_limit"], n_sub=case["n_sub"],
        traces=case["traces"], integ0=case.get("integ0"), residual=case.get("residual"),
        disturbance=case.get("disturbance"), threads=threads)


def _digest(a: np.ndarray) -> str:
    return hashlib.blake2b(np.ascontiguousarray(a).tobytes(), digest_size=8).hexdigest()


def lane_records(res: LaneResults) -> list[dict[str, str]]:
    """Per lane: a digest of each output."""
    out = []
    for i in range(res.y.size):
        rec = {"max_fe": _digest(res.max_following_error[i]),
               "rms_fe": _digest(res.rms_following_error[i]), "y": _digest(res.y[i]),
               "tripped": str(bool(res.tripped[i])), "n_run": str(int(res.n_run[i]))}
        if res.feedback is not None and res.output is not None:
            rec["feedback"] = _digest(res.feedback[i])
            rec["output"] = _digest(res.output[i])
        out.append(rec)
    return out


def _reference() -> dict[str, list[dict[str, str]]]:
    data: dict[str, list[dict[str, str]]] = json.loads(REFERENCE.read_text())
    return data


@pytest.mark.parametrize("name", sorted(cases()))
def test_twin_kernel_matches_scalar_reference(name: str) -> None:
    want = _reference()[name]
    got = lane_records(run_case(cases()[name]))
    assert len(got) == len(want)
    bad = [i for i, (g, w) in enumerate(zip(got, want, strict=True)) if g != w]
    assert not bad, f"{name}: lanes {bad[:10]} differ from the scalar kernel"


def test_reference_cases_reach_every_branch() -> None:
    # The cases are only a proof if they trip, saturate and diverge somewhere: count them.
    tripped = total = saturated = 0
    for name, case in cases().items():
        res = run_case(case)
        tripped += int(res.tripped.sum())
        total += res.y.size
        if res.output is not None:
            limit = [m.out_max for m in case["models"]] if isinstance(
                case["models"], list) else [case["models"].out_max] * res.y.size
            saturated += sum(1 for i, m in enumerate(limit) if m > 0 and np.nanmax(
                np.abs(res.output[i])) > m)
        assert np.all(np.isfinite(res.y[~res.tripped])), name
    assert 0.1 * total < tripped < 0.7 * total
    assert saturated > 5


def test_threads_change_nothing() -> None:
    case = cases()["mmc_speed_pi"]
    assert lane_records(run_case(case, threads=2)) == lane_records(run_case(case, threads=1))


if __name__ == "__main__" and "--write" in sys.argv:
    REFERENCE.write_text(json.dumps({k: lane_records(run_case(c)) for k, c in cases().items()},
                                    indent=0, sort_keys=True) + "\n")
    print(f"wrote {REFERENCE}")
