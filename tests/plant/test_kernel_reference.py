"""The kernel's outputs, bit for bit, against stored outputs of the scalar kernel it replaced.

``tests/data/kernel_reference.json`` holds, for every lane of the cases below, a 64-bit
digest of every output array of :func:`taguchi_tune.plant.run_lanes` (50 ms logs of encoder and
load position, the per-sample trace of position, DAC word, motor speed and torque, the error
statistics) and the status, trip sample and trip axis. It was written by the scalar kernel of
commit 44b22ba (one lane at a time, before the lane-blocked layout, docs/plant-model.md §7)
with ``python tests/plant/test_kernel_reference.py --write``; regenerating it with the kernel
under test would make these tests pass trivially, so it is only rewritten when the model
changes on purpose. The cases:

- *demo*: every unit M1-M8 of the demo's machine alone (its unit overrides, the single-axis
  Design of Experiment I), the L9(3^4) stage around its Table 1 gains at the three feedrates;
- *random*: random gain sets on the three motor classes, with the model's switches varied
  (computation delay, current lag, quantization, DAC rounding, noise, friction steps, ripple,
  vibration alarm), many of which saturate the DAC or the torque, or trip;
- *machine*: the Eclipse with the fixed rod connected (8 coupled axes per lane), one Design of
  Experiment II stage plus rows that trip, and disconnected runs.

The reference was written on a CPU without AVX-512. On one with it, numpy dispatches its
float64 ``sin``/``exp``/``arctan2`` loops to AVX-512 code that rounds some results differently in
the last bit, so the kernel's *inputs* (ripple tables, noise, friction profiles, the machine's
kinematics, all computed with numpy before the kernel runs) differ by an ulp and the digests with
them. There the cases run in a child process with those numpy targets switched off
(``NPY_DISABLE_CPU_FEATURES``, read by numpy at import), so the kernel sees the inputs the
reference was made from; the kernel itself (numba, no vector math library) is the same code.

The C port (``bench/c_axis``, an independent implementation of the single-axis path) is
checked against the kernel bit for bit in ``test_kernel_c_port.py`` and in
``bench/kernel_c_vs_numba.py``.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from taguchi_tune.control import Gains
from taguchi_tune.plant import AxisRequest, _simulate, simulate
from taguchi_tune.plant._lanes import LaneTraces
from taguchi_tune.plant.eclipse import (
    ACTUATED_AXES,
    AXIS_GROUPS,
    MachineModel,
    MachineRequest,
    _machine,
    simulate_machine,
    table1_gains,
)

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "kernel_reference.json"
L9 = ((1, 1, 1, 1), (1, 2, 2, 2), (1, 3, 3, 3), (2, 1, 2, 3), (2, 2, 3, 1), (2, 3, 1, 2),
      (3, 1, 3, 2), (3, 2, 1, 3), (3, 3, 2, 1))
FEEDS = (1350.0, 4000.0, 6800.0)


def _l9_gains(base: Gains, mult: tuple[float, float, float], levels: tuple[int, ...]) -> Gains:
    kp, ki, kl, kf = (v * mult[lv - 1] for v, lv in zip(
        (base.kp, base.ki, base.kl, base.kf), levels, strict=True))
    return Gains(kp=kp, ki=ki, kl=kl, kf=kf)


def demo_requests() -> list[AxisRequest]:
    """Each demo unit alone on the L9 stage around its Table 1 gains, three feedrates."""
    model = MachineModel()
    base = table1_gains()
    reqs = []
    for axis in ACTUATED_AXES:
        over = model.unit_overrides(axis)
        for row, levels in enumerate(L9):
            g = _l9_gains(base[axis], (0.5, 1.0, 2.0), levels)
            for feed in FEEDS:
                reqs.append(AxisRequest(motor=AXIS_GROUPS[axis], gains=g, feedrate=feed,
                                        axis=axis, seed=1000 * row + int(feed),
                                        overrides=over))
    return reqs


def random_requests(n: int = 96) -> list[AxisRequest]:
    """Random gains (log-uniform, often saturating or unstable) and model switches."""
    rng = np.random.default_rng(20261218)
    motors = ("CSMG-06", "CSMG-04", "CSMG-02")
    switches: tuple[dict[str, float], ...] = (
        {}, {}, {"delay_sub": 4.0}, {"delay_sub": 0.0}, {"tau_current": 0.0},
        {"quantize": 0.0}, {"dac_round": 0.0}, {"enc_noise": 0.0, "vnoise_w": 0.0},
        {"fric_step": 0.5}, {"ripple_amp": 0.0}, {"cog_amp": 0.0, "cog_per_rev": 50.0},
        {"vib_level": 0.0}, {"w_stribeck": 0.0}, {"fe_limit": 400.0},
        {"fc_pos": 0.0, "fc_neg": 0.0}, {"overload_s": 0.02, "vib_level": 0.0},
        {"vib_level": 0.0, "dac_round": 0.0},
    )
    reqs = []
    for i in range(n):
        kp = float(np.exp(rng.uniform(np.log(20.0), np.log(900.0))))
        ki = float(rng.choice([0.0, rng.uniform(0.0, 40.0)]))
        kl = float(rng.choice([0.0, rng.uniform(0.0, 30000.0)]))
        kf = float(rng.uniform(0.0, 2500.0))
        kd = float(rng.choice([0.0, 0.0, rng.uniform(0.0, 1500.0)]))
        over = dict(switches[i % len(switches)])
        if i % 5 == 0:
            over["fric_var"] = 0.2
        reqs.append(AxisRequest(motor=motors[i % 3], gains=Gains(kp, ki, kl, kf, kd),
                                feedrate=float(FEEDS[int(rng.integers(3))]), axis=f"R{i}",
                                seed=int(rng.integers(1 << 40)), overrides=over or None))
    return reqs


def machine_requests() -> list[MachineRequest]:
    """One DOE II stage (9 rows x 3 feedrates), three rows that trip, two disconnected runs."""
    base = table1_gains()
    reqs = []
    for row, levels in enumerate(L9):
        gains = {a: _l9_gains(base[a], (0.8, 1.0, 1.2), levels) for a in ACTUATED_AXES}
        for feed in (0.6, 1.2, 2.4):
            reqs.append(MachineRequest(gains, feed, seed=row))
    for row, scale in enumerate((4.0, 6.0, 10.0)):
        hot = {a: Gains(kp=base[a].kp * scale, ki=base[a].ki, kl=base[a].kl, kf=base[a].kf)
               for a in ACTUATED_AXES}
        reqs.append(MachineRequest(hot, 1.2, seed=50 + row))
    for feed in (0.6, 2.4):
        reqs.append(MachineRequest(base, feed, seed=7, connected=False))
    return reqs


def _digest(a: np.ndarray) -> str:
    return hashlib.blake2b(np.ascontiguousarray(a).tobytes(), digest_size=8).hexdigest()


def lane_records(raw: LaneTraces) -> list[dict[str, Any]]:
    """Per lane: digests of every output array, and the status, trip sample and axis."""
    out = []
    for i in range(raw.status.size):
        out.append({
            "log_pos": _digest(raw.log_pos[i]), "log_load": _digest(raw.log_load[i]),
            "trace": _digest(raw.trace[i]),
            "stats": _digest(np.stack([raw.max_abs_error[i], raw.sum_sq_error[i],
                                       raw.n_samples[i]])),
            "status": int(raw.status[i]), "trip_step": int(raw.trip_step[i]),
            "trip_axis": int(raw.trip_axis[i]),
        })
    return out


def _capture(module: Any, run: Any) -> LaneTraces:
    """Run ``run()`` and return the raw :class:`LaneTraces` of its one ``run_lanes`` call."""
    seen: list[LaneTraces] = []
    original = module.run_lanes

    def spy(*args: Any, **kwargs: Any) -> LaneTraces:
        raw = original(*args, **kwargs)
        seen.append(raw)
        return raw

    module.run_lanes = spy
    try:
        run()
    finally:
        module.run_lanes = original
    assert len(seen) == 1
    return seen[0]


def case_records(case: str, threads: int | None = None) -> list[dict[str, Any]]:
    """The per-lane records of one case, from the kernel as it stands."""
    if case == "machine":
        reqs = machine_requests()
        raw = _capture(_machine, lambda: simulate_machine(reqs, trace_every=1, threads=threads))
    else:
        areqs = demo_requests() if case == "demo" else random_requests()
        raw = _capture(_simulate, lambda: simulate(areqs, threads=threads))
    return lane_records(raw)


CASES = ("demo", "random", "machine")


def _wide_numpy_targets() -> list[str]:
    """numpy's enabled dispatch targets beyond AVX2 (``X86_V4``, ``AVX512_*``) in this process."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [t for t in __cpu_dispatch__
            if (t == "X86_V4" or t.startswith("AVX512")) and __cpu_features__.get(t, False)]


def reference_records(case: str, threads: int | None = None) -> list[dict[str, Any]]:
    """:func:`case_records` under the numpy dispatch the reference was written with."""
    wide = _wide_numpy_targets()
    if not wide:
        return case_records(case, threads)
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(wide))
    out = subprocess.run([sys.executable, __file__, "--records", case, str(threads or 0)],
                         env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out)


@pytest.fixture(scope="module")
def reference() -> dict[str, list[dict[str, Any]]]:
    return json.loads(REFERENCE.read_text())


@pytest.mark.parametrize("case", CASES)
def test_every_lane_is_bit_identical_to_the_scalar_kernel(case: str, reference) -> None:
    got = reference_records(case, threads=2)
    want = reference[case]
    assert len(got) == len(want)
    wrong = [(i, k) for i, (g, w) in enumerate(zip(got, want, strict=True))
             for k in w if g[k] != w[k]]
    assert not wrong, f"{len(wrong)} outputs differ, first: {wrong[:8]}"


def test_the_random_case_saturates_the_dac_and_the_torque() -> None:
    reqs = random_requests()
    res = simulate(reqs)
    dac_max = [float(np.max(np.abs(r.dac))) for r in res]
    assert sum(d >= 32767.0 for d in dac_max) >= 5  # rounded and clamped DAC words
    assert any(d > 32767.0 for d in dac_max)  # the switch without DAC rounding
    peak = {"CSMG-06": 5.73, "CSMG-04": 3.82, "CSMG-02": 1.91}
    at_limit = [float(np.max(np.abs(r.torque))) >= 0.999 * peak[q.motor]
                for r, q in zip(res, reqs, strict=True)]
    assert sum(at_limit) >= 5  # the drive's torque limit


def test_the_reference_covers_trips_and_saturation(reference) -> None:
    # The cases must exercise what the kernel's masks and compaction handle: lanes that trip
    # early, late and not at all, for several reasons, on one axis and on the machine.
    for case in CASES:
        status = [r["status"] for r in reference[case]]
        assert 0 in status
    rand = [r["status"] for r in reference["random"]]
    assert len({s for s in rand if s}) >= 3  # several trip reasons
    steps = [r["trip_step"] for r in reference["random"] if r["status"]]
    assert min(steps) < 200 and max(steps) > 2000
    machine = [r for r in reference["machine"] if r["status"]]
    assert machine and len({r["trip_axis"] for r in machine}) >= 1


if __name__ == "__main__":
    if sys.argv[1:2] == ["--records"] and len(sys.argv) == 4:
        print(json.dumps(case_records(sys.argv[2], threads=int(sys.argv[3]) or None)))
        raise SystemExit(0)
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/plant/test_kernel_reference.py --write")
    if _wide_numpy_targets():
        raise SystemExit("write the reference with NPY_DISABLE_CPU_FEATURES set (see above)")
    doc = {case: case_records(case, threads=2) for case in CASES}
    REFERENCE.write_text(json.dumps(doc, indent=0) + "\n")
    for case, recs in doc.items():
        codes = [r["status"] for r in recs]
        print(case, len(recs), "lanes, status counts", {c: codes.count(c) for c in set(codes)})
