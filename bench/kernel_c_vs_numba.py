"""The numba kernel against a C port of its single-axis path: same outputs, and the speed.

``bench/c_axis/axis_kernel.c`` is the single-axis path of
:func:`taguchi_tune.plant._kernel.run_kernel` written as plain scalar C, one lane at a time
(same model, same noise generator, same arithmetic order). This script compiles it into a
temporary folder with ``cc -O3 -march=native -ffp-contract=off`` (full optimisation for this
CPU, no FMA contraction, which would change the rounding) and, for comparison, ``-O2``, runs
them and the kernel on the same inputs (the paper's M5 stroke at the three feedrates, Table 1,
final, stage-3 and tripping gains, one seed per lane: lanes of the full CSMG-04 model with
gravity, friction, ripple, noise and quantization), checks that every output (the 50 ms logs,
the per-sample trace, the error statistics, status and trip sample) is bit-identical, and
times them alternately, best of ``--repeat``, on one core: wall time, and the calling
thread's CPU time, which other processes on a shared machine do not inflate. The kernel on 2
threads against 1 (wall time) is timed on twice the lanes in the same loop.

Prints one JSON document: ``{"identical": ..., "numba_over_c": ..., "numba_over_c_cpu_time":
..., "threads_2_over_1": ..., "numba_axis_steps_per_s": ..., "c_axis_steps_per_s": ...,
"load_average": [before, after], ...}``; exits 1 unless the outputs are bit-identical.

With ``--asm`` it also counts the packed AVX2 arithmetic in the kernel's machine code
(``"vector_code"``: vectorised loops, ``vmulpd``/``vaddpd``/``vdivpd`` on ``ymm``, FMA).

Usage: ``python bench/kernel_c_vs_numba.py --json [--lanes L] [--repeat R] [--cc CC] [--asm]``
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

from taguchi_tune.control import stroke_up_down
from taguchi_tune.plant import _layout as P
from taguchi_tune.plant import axis_model, pack_axis, run_lanes
from taguchi_tune.plant._numerics import discretize
from taguchi_tune.plant.units import pulse50_to_counts_per_s

HERE = pathlib.Path(__file__).resolve().parent
SOURCE = HERE / "c_axis" / "axis_kernel.c"
N_SUB = 8
TS = 1e-3
LOG_EVERY = 50
GAIN_SETS = ((80.0, 4.0, 800.0, 100.0, 0.0), (200.0, 1.0, 500.0, 1300.0, 0.0),
             (190.0, 3.0, 1000.0, 1200.0, 0.0), (600.0, 1.0, 500.0, 1300.0, 0.0))
FEEDS = (1350.0, 4000.0, 6800.0)


#: The C port's compiler flags: full optimisation for this CPU, but no FMA contraction (which
#: would change the rounding of ``a * b + c``; the kernel is compiled without it too).
CFLAGS = ("-O3", "-march=native", "-ffp-contract=off")


def build(cc: str, folder: pathlib.Path, flags: tuple[str, ...] = CFLAGS) -> ctypes.CDLL:
    """Compile the C port with ``cc flags`` and load it."""
    lib = folder / ("libaxis" + "".join(flags).replace("=", "") + ".so")
    subprocess.run([cc, *flags, "-shared", "-fPIC", "-o", str(lib), str(SOURCE), "-lm"],
                   check=True)
    so = ctypes.CDLL(str(lib))
    if so.axis_n_params() != P.N_PARAMS:
        raise SystemExit(f"C port has {so.axis_n_params()} parameters, the kernel {P.N_PARAMS}")
    return so


def inputs(n_lanes: int) -> dict[str, np.ndarray]:
    """Lanes of the full CSMG-04 model: gains x feedrates x seeds, padded to one length."""
    model = axis_model("CSMG-04")
    par = pack_axis(model, N_SUB)
    combos = [(g, f) for g in GAIN_SETS for f in FEEDS]
    trajs = [stroke_up_down(pulse50_to_counts_per_s(f), model.stroke_counts, ts_s=TS)
             for _, f in combos]
    n_max = max(t.n_steps for t in trajs)
    cmd = np.empty((n_lanes, n_max))
    steps = np.empty(n_lanes, dtype=np.int64)
    gains = np.empty((n_lanes, 5))
    for lane in range(n_lanes):
        (g, _), t = combos[lane % len(combos)], trajs[lane % len(combos)]
        cmd[lane, : t.n_steps] = t.command
        cmd[lane, t.n_steps:] = t.command[-1]
        steps[lane] = t.n_steps
        gains[lane] = g
    phi = np.zeros((5, 5))
    gam = np.zeros((5, 3))
    discretize(par, 1.0, TS / N_SUB, phi, gam)
    return {"cmd": cmd, "steps": steps, "par": np.tile(par, (n_lanes, 1)), "gains": gains,
            "ext": np.full(n_lanes, model.gravity_torque), "seeds": np.arange(n_lanes),
            "phi": np.tile(phi.ravel(), (n_lanes, 1)), "gam": np.tile(gam.ravel(), (n_lanes, 1))}


def run_numba(d: dict[str, np.ndarray], trace_every: int = 1, threads: int = 1):
    """The numba kernel on ``threads`` threads (every sample traced unless ``trace_every``
    is 0)."""
    n_lanes = d["cmd"].shape[0]
    return run_lanes(d["cmd"][:, None, :], d["steps"], d["par"][:, None, :],
                     d["gains"][:, None, :], ext_torque=d["ext"].reshape(n_lanes, 1, 1),
                     seeds=d["seeds"], ts_s=TS, n_sub=N_SUB, log_every=LOG_EVERY,
                     trace_every=trace_every, threads=threads)


def run_c(so: ctypes.CDLL, d: dict[str, np.ndarray], trace_every: int = 1
          ) -> dict[str, np.ndarray]:
    """The C port on the same inputs; outputs shaped as :class:`LaneTraces`' for one axis."""
    n_lanes, n_max = d["cmd"].shape
    n_log = (n_max - 1) // LOG_EVERY + 1
    out = {"log_pos": np.full((n_lanes, n_log), np.nan),
           "log_load": np.full((n_lanes, n_log), np.nan),
           "trace": np.full((n_lanes, n_max, 4), np.nan), "stats": np.zeros((n_lanes, 3)),
           "status": np.zeros(n_lanes, dtype=np.int64),
           "trip_step": np.zeros(n_lanes, dtype=np.int64)}

    def ptr(a: np.ndarray) -> ctypes.c_void_p:
        return ctypes.c_void_p(a.ctypes.data)

    arrays = {k: np.ascontiguousarray(v) for k, v in d.items()}
    so.axis_run_lanes(
        ctypes.c_int64(n_lanes), ctypes.c_int64(n_max), ptr(arrays["cmd"]), ptr(arrays["steps"]),
        ptr(arrays["par"]), ptr(arrays["gains"]), ptr(arrays["ext"]), ptr(arrays["phi"]),
        ptr(arrays["gam"]), ptr(arrays["seeds"]), ctypes.c_double(TS), ctypes.c_int64(N_SUB),
        ctypes.c_int64(LOG_EVERY), ctypes.c_int64(trace_every), ctypes.c_int64(n_log),
        ctypes.c_int64(n_max), ptr(out["log_pos"]), ptr(out["log_load"]), ptr(out["trace"]),
        ptr(out["stats"]), ptr(out["status"]), ptr(out["trip_step"]))
    return out


def compare(raw, c: dict[str, np.ndarray]) -> tuple[float, bool]:
    """Largest absolute difference over all outputs (NaN where both are NaN counts as 0)."""
    pairs = [(raw.log_pos[:, 0], c["log_pos"]), (raw.log_load[:, 0], c["log_load"]),
             (raw.trace[:, 0], c["trace"]),
             (np.stack([raw.max_abs_error[:, 0], raw.sum_sq_error[:, 0], raw.n_samples[:, 0]],
                       axis=1), c["stats"]),
             (raw.status.astype(float), c["status"].astype(float)),
             (raw.trip_step.astype(float), c["trip_step"].astype(float))]
    worst, identical = 0.0, True
    for a, b in pairs:
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            return float("inf"), False
        m = ~np.isnan(a)
        if m.any():
            diff = np.abs(a[m] - b[m])
            # relative to the magnitude for large values (sums of squares), absolute otherwise
            rel = diff / np.maximum(1.0, np.abs(a[m]))
            worst = max(worst, float(rel.max()))
            identical &= bool(np.array_equal(a[m], b[m]))
    return worst, identical


def _best(fn, repeat: int) -> tuple[float, float]:
    """Best wall time and best CPU time of the calling thread (what preemption by other
    processes does not inflate) over ``repeat`` calls."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.thread_time()
        fn()
        cpu = min(cpu, time.thread_time() - c0)
        wall = min(wall, time.perf_counter() - w0)
    return wall, cpu


def vector_code(d: dict[str, np.ndarray]) -> dict[str, int]:
    """Count packed AVX2 arithmetic in the kernel's machine code (a fresh compile: numba does
    not keep the code of cached functions for inspection)."""
    import re

    import numba

    from taguchi_tune.plant import _kernel

    fresh = numba.njit(fastmath=False, error_model="numpy", nogil=True)(
        _kernel.run_kernel.py_func)
    saved = _kernel.run_kernel
    _kernel.run_kernel = fresh
    import taguchi_tune.plant._lanes as lanes_mod

    lanes_mod.run_kernel = fresh
    try:
        run_numba(d, trace_every=0)
    finally:
        _kernel.run_kernel = saved
        lanes_mod.run_kernel = saved
    sig = fresh.signatures[0]
    asm = fresh.inspect_asm(sig)
    ir = fresh.inspect_llvm(sig)
    return {"vectorised_loops": len(re.findall(r"^vector\.body[\w.]*:", ir, re.M)),
            "vmulpd_ymm": len(re.findall(r"vmulpd\s[^\n]*ymm", asm)),
            "vaddpd_ymm": len(re.findall(r"vaddpd\s[^\n]*ymm", asm)),
            "vdivpd_ymm": len(re.findall(r"vdivpd\s[^\n]*ymm", asm)),
            "fma": len(re.findall(r"vfn?m(add|sub)", asm))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON (the default output)")
    ap.add_argument("--lanes", type=int, default=48)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cc", default="cc")
    ap.add_argument("--asm", action="store_true",
                    help="also count the packed AVX2 instructions of the kernel (compiles it)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        ports = {"O3": build(args.cc, pathlib.Path(tmp)),
                 "O2": build(args.cc, pathlib.Path(tmp), ("-O2", "-ffp-contract=off"))}
        d = inputs(args.lanes)
        raw = run_numba(d)  # compile / load the cache outside the timing
        checks = {name: compare(raw, run_c(so, d)) for name, so in ports.items()}
        diff = max(v[0] for v in checks.values())
        identical = all(v[1] for v in checks.values())
        steps = int(np.sum(np.where(raw.status != 0, raw.trip_step + 1, d["steps"])))
        # Timed without the per-sample trace (as campaigns run), alternating, best of repeats;
        # the threads' comparison on twice the lanes, so that both threads have a full block.
        d2 = inputs(2 * args.lanes)
        raw2 = run_numba(d2, trace_every=0)
        steps2 = int(np.sum(np.where(raw2.status != 0, raw2.trip_step + 1, d2["steps"])))
        t: dict[str, list[tuple[float, float]]] = {}
        jobs = {"numba": lambda: run_numba(d, trace_every=0),
                "c_O3": lambda: run_c(ports["O3"], d, trace_every=0),
                "c_O2": lambda: run_c(ports["O2"], d, trace_every=0),
                "numba_1t": lambda: run_numba(d2, trace_every=0),
                "numba_2t": lambda: run_numba(d2, trace_every=0, threads=2)}
        for _ in range(args.repeat):
            for name, fn in jobs.items():
                t.setdefault(name, []).append(_best(fn, 1))
    wall = {k: min(w for w, _ in v) for k, v in t.items()}
    cpu = {k: min(c for _, c in v) for k, v in t.items()}
    out = {"max_abs_diff": diff, "identical": identical, "within_1e-9": diff <= 1e-9,
           "numba_axis_steps_per_s": steps / wall["numba"],
           "c_axis_steps_per_s": steps / wall["c_O3"],
           "numba_over_c": wall["c_O3"] / wall["numba"],
           "numba_over_c_cpu_time": cpu["c_O3"] / cpu["numba"],
           "numba_over_c_O2": wall["c_O2"] / wall["numba"],
           "numba_over_c_O2_cpu_time": cpu["c_O2"] / cpu["numba"],
           "numba_cpu_axis_steps_per_s": steps / cpu["numba"],
           "c_cpu_axis_steps_per_s": steps / cpu["c_O3"],
           "threads_2_over_1": wall["numba_1t"] / wall["numba_2t"],
           "numba_2_threads_axis_steps_per_s": steps2 / wall["numba_2t"],
           "lanes": args.lanes, "steps": steps, "repeat": args.repeat,
           "tripped_lanes": int(np.sum(raw.status != 0)),
           "cc": " ".join([args.cc, *CFLAGS]), "cc_version": _cc_version(args.cc),
           "load_average": [load_before, os.getloadavg()[0]]}
    if args.asm:
        out["vector_code"] = vector_code(inputs(8))
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0 if identical else 1


def _cc_version(cc: str) -> str:
    run = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False)
    return run.stdout.splitlines()[0] if run.stdout else "?"


if __name__ == "__main__":
    raise SystemExit(main())
