"""The twin's lane-blocked kernel against the scalar kernel it replaced: speed, bit for bit.

Three pre-tune sweeps of the twin strategy (docs/twin.md §6), ``--gain-sets`` random gain sets
at three noise levels each, on one thread:

* ``m2``: the twin fitted to M2's Design of Experiment I traces (the MMC filter on a speed_pi
  drive, 8 sub-steps a period, a 4-harmonic position-periodic disturbance), its parameters
  written out below;
* ``m2_no_ripple``: the same without the disturbance (M7's twin has none);
* ``linuxcnc``: the LinuxCNC example axis's twin (pid.c on a velocity drive with a 10 ms lag,
  the dead band after it, 1 sub-step, 0.001 mm counts).

For each: lane-periods per second of ``bench/twin_scalar_kernel.py`` (the scalar kernel) and
of :mod:`taguchi_tune.twin._kernel`, best of ``--repeats``, their ratio, and whether every
lane's outputs are bit-identical; then the blocked kernel on every core (``threads``) and
its ratio. The packed instructions in the blocked kernel's machine code are counted
(``--asm``, ``inspect_asm`` of a fresh compile): ``vmulpd``/``vaddpd`` on ``ymm``/``zmm``
registers are the vectorised passes, ``vmulsd``/``vaddsd`` the scalar code.

Usage: ``python bench/twin_kernel.py --json [--gain-sets 1000] [--repeats 3] [--asm]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import twin_scalar_kernel  # noqa: E402

from taguchi_tune.control.trajectory import stroke_up_down  # noqa: E402
from taguchi_tune.plant._lanes import max_threads  # noqa: E402
from taguchi_tune.twin import _kernel, simulate  # noqa: E402
from taguchi_tune.twin.laws import Law  # noqa: E402
from taguchi_tune.twin.model import TwinModel  # noqa: E402
from taguchi_tune.twin.simulate import Stroke, run_lanes  # noqa: E402

#: The twin fitted to M2's DOE I traces (``bench/twin_fit.py``, unit variation on).
M2 = TwinModel(
    "speed_pi", gain=20.876472925891544, tau1=0.0032965185487787065, kpv=1344.0598063740163,
    kiv=40961.10263605442, coulomb=0.000136, quantum=1.0, delay=0.9134572773939058,
    load=855963.073128904).with_ripple(8194.70594243535, (
        1809963.5258843238, -4533069.648312628, 1095669.4325241577, 77522.17306237378,
        -296907.4421940109, -235904.87687197147, -69205.53490479385, -117828.71414072652,
        -143630.89888179238, -36932.80962500236, 138323.93960106227, 336927.82404484286,
        -686559.5504193732, 4090937.3339413158, -12755222.51750842, -1223879.9195396504))
LINUXCNC = TwinModel("velocity", gain=1.0, tau1=0.01, deadband=0.2, deadband_after=1.0,
                     quantum=0.001)


def _strokes(speeds: tuple[float, ...], length: float, accel: float) -> list[Stroke]:
    out = []
    for v in speeds:
        traj = stroke_up_down(v, length, accel_counts_s2=accel, dwell_s=0.3)
        out.append(Stroke({"speed": v}, traj.command, 0.0, 1e-3, 50))
    return out


def workloads(n: int) -> dict[str, dict[str, Any]]:
    """Each sweep's law, gain sets, model, strokes and kernel options."""
    rng = np.random.default_rng(0)
    mmc = [{"KP": 190 * a, "KI": 3 * b, "KL": 600 * c, "KF": 1200 * d}
           for a, b, c, d in rng.uniform(0.5, 1.5, (n, 4))]
    pid = [{"Pgain": 60 * a, "Igain": 200 * b, "FF1": d, "FF2": 0.001 * c}
           for a, b, c, d in rng.uniform(0.3, 1.7, (n, 4))]
    counts = _strokes((26000.0, 77000.0, 130000.0), 81920.0, 2.0e6)
    mm = _strokes((25.0, 60.0, 100.0), 100.0, 1000.0)
    return {
        "m2": dict(law=Law("mmc"), gains=mmc, model=M2, strokes=counts, align=0, n_sub=8),
        "m2_no_ripple": dict(law=Law("mmc"), gains=mmc, model=M2.with_ripple(0.0, ()),
                             strokes=counts, align=0, n_sub=8),
        "linuxcnc": dict(law=Law("linuxcnc_pid"), gains=pid, model=LINUXCNC, strokes=mm,
                         align=1, n_sub=1),
    }


def _sweep(w: dict[str, Any], threads: int) -> simulate.LaneResults:
    n_lev = len(w["strokes"])
    lanes = [g for g in w["gains"] for _ in range(n_lev)]
    tabs = [i for _ in w["gains"] for i in range(n_lev)]
    return run_lanes(w["law"], lanes, w["model"], w["strokes"], tabs, align=w["align"],
                     n_sub=w["n_sub"], threads=threads)


def _timed(kernel: Any, w: dict[str, Any], threads: int, repeats: int
           ) -> tuple[float, simulate.LaneResults]:
    simulate.run_twin_kernel = kernel
    try:
        _sweep(dict(w, gains=w["gains"][:4]), threads)  # compiled or loaded from the cache
        best, res = np.inf, None
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = _sweep(w, threads)
            best = min(best, time.perf_counter() - t0)
    finally:
        simulate.run_twin_kernel = _kernel.run_twin_kernel
    assert res is not None
    return best, res


def _same(a: simulate.LaneResults, b: simulate.LaneResults) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in (
        "max_following_error", "rms_following_error", "y", "tripped", "n_run"))


def packed_instructions(w: dict[str, Any]) -> dict[str, int]:
    """Packed double-precision multiplies and adds in the blocked kernel's machine code, on
    ``w`` (a fresh compile: numba cannot show the machine code of cached functions)."""
    import numba

    jit = numba.njit(fastmath=False, error_model="numpy", nogil=True)
    fresh_mode = jit(_kernel._run_mode.py_func)
    fresh = jit(_kernel.run_twin_kernel.py_func)
    saved = _kernel._run_mode
    _kernel._run_mode = fresh_mode  # the global the fresh caller compiles against
    try:
        _timed(fresh, dict(w, gains=w["gains"][:2]), 1, 1)
    finally:
        _kernel._run_mode = saved
    text = "\n".join(fresh_mode.inspect_asm().values())
    return {f"{op} {reg}": len(re.findall(rf"\b{op}\s[^\n]*%{reg}", text))
            for op in ("vmulpd", "vaddpd", "vmulsd", "vaddsd") for reg in ("xmm", "ymm", "zmm")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--gain-sets", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--asm", action="store_true",
                    help="also count the packed instructions of the kernel (compiles it)")
    args = ap.parse_args()
    rows = []
    threads = max_threads()
    for name, w in workloads(args.gain_sets).items():
        t_old, r_old = _timed(twin_scalar_kernel.run_twin_kernel, w, 1, args.repeats)
        t_new, r_new = _timed(_kernel.run_twin_kernel, w, 1, args.repeats)
        t_thr, r_thr = _timed(_kernel.run_twin_kernel, w, threads, args.repeats)
        periods = int(r_new.n_run.sum())
        rows.append({
            "workload": name, "lanes": int(r_new.n_run.size), "lane_periods": periods,
            "n_sub": w["n_sub"], "tripped": int(r_new.tripped.sum()),
            "scalar_s": t_old, "blocked_s": t_new,
            "scalar_lane_periods_per_s": periods / t_old,
            "blocked_lane_periods_per_s": periods / t_new,
            "blocked_over_scalar": t_old / t_new,
            "bit_identical": _same(r_old, r_new),
            "threads": threads, "blocked_threads_s": t_thr,
            "threads_over_one": t_new / t_thr, "threads_bit_identical": _same(r_new, r_thr)})
    out = {"machine": {"cpu": platform.processor() or platform.machine(),
                       "cores": os.cpu_count(), "python": platform.python_version()},
           "block_lanes": _kernel.W, "workloads": rows}
    if args.asm:
        out["instructions"] = packed_instructions(workloads(4)["m2"])  # one signature
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for r in rows:
            print(f"{r['workload']:>14}: {r['blocked_over_scalar']:.2f}x the scalar kernel "
                  f"({r['blocked_lane_periods_per_s']:.3g} lane-periods/s), bit-identical "
                  f"{r['bit_identical']}; {r['threads']} threads {r['threads_over_one']:.2f}x")


if __name__ == "__main__":
    main()
