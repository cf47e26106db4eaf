"""Simulator throughput: axis control steps per second of the compiled kernel, full model.

One axis step is one control sample (Ts = 1 ms) of one axis, its 8 plant sub-steps included.
Measures the kernel with 1 thread and with ``--threads`` (default: all numba threads), each
repeated and the best kept (other processes share the cores), and compares in the same run
against the same model written plainly in Python (a shorter run) and against python-control's
``input_output_response`` on the same loop linearised (the Ts-lifted discrete system).

Usage: ``python bench/sim_throughput.py --json [--threads N] [--lanes L] [--repeat R]``
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numba
import numpy as np

from taguchi_tune.control import stroke_up_down
from taguchi_tune.plant import _layout as P
from taguchi_tune.plant import axis_model, pack_axis, run_lanes
from taguchi_tune.plant._numerics import discretize
from taguchi_tune.plant.units import pulse50_to_counts_per_s

GAINS = (80.0, 4.0, 800.0, 100.0, 0.0)
N_SUB = 8
TS = 1e-3


def _kernel_rate(cmd, n, par, gains, threads: int, repeat: int) -> float:
    best = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        run_lanes(cmd, n, par, gains, seeds=np.arange(cmd.shape[0]), threads=threads)
        best = max(best, float(np.sum(n)) / (time.perf_counter() - t0))
    return best


def _python_rate(m, command: np.ndarray) -> float:
    """The same axis model as the kernel, written as a plain Python loop (one axis)."""
    p = pack_axis(m, N_SUB)
    dt = TS / N_SUB
    phi = np.zeros((5, 5))
    gam = np.zeros((5, 3))
    discretize(p, 1.0, dt, phi, gam)
    phi_l, gam_l = phi.tolist(), gam.tolist()
    rpc = 2 * math.pi / p[P.COUNTS_PER_REV]
    x = [command[0] * rpc, 0.0, command[0] * rpc, 0.0, 0.0]
    rng = np.random.default_rng(0)
    kp, ki, kl, kf, kd = GAINS
    s_sum = e_prev = dac_prev = integ = 0.0
    c_prev = command[0]
    fc_max = max(p[P.FC_POS], p[P.FC_NEG]) * p[P.STICTION_RATIO]
    w_eps = max(p[P.W_EPS], 1.5 * fc_max * dt / p[P.J_LOAD])
    t0 = time.perf_counter()
    for k in range(command.size):
        pos = math.floor(x[0] / rpc + p[P.ENC_NOISE] * rng.standard_normal())
        vn = p[P.VNOISE_W] * rng.standard_normal()
        e = command[k] - pos
        s_sum = min(max(s_sum + e, -kl), kl)
        u = (kp * e + ki * s_sum + kd * (e - e_prev) + kf * (command[k] - c_prev)) / 32.0
        dac = min(max(math.floor(u + 0.5), -32767.0), 32767.0)
        e_prev, c_prev = e, command[k]
        fmul = 1.0 + p[P.FRIC_VAR] * math.sin(x[2] * 2 * math.pi / p[P.FRIC_PERIOD])
        screw = p[P.SCREW_AMP] * math.sin(x[2])
        for j in range(N_SUB):
            word = dac_prev if j < p[P.DELAY_SUB] else dac
            err = word * p[P.W_FULL] / 32767.0 + p[P.OFFSET_W] + vn - x[1]
            tpk = p[P.TORQUE_PEAK]
            integ = min(max(integ + p[P.KI_SPEED] * dt * err, -tpk), tpk)
            tc = min(max(p[P.KP_SPEED] * err + integ, -tpk), tpk)
            dm = (p[P.RIPPLE_AMP] * x[4] * math.sin(24 * x[0])
                  + p[P.COG_AMP] * math.sin(72 * x[0]))
            wl = x[3]
            fc = p[P.FC_POS] if wl > 0 else p[P.FC_NEG]
            fc *= 1 + (p[P.STICTION_RATIO] - 1) * math.exp(-(wl / p[P.W_STRIBECK]) ** 2)
            dl = screw - fc * fmul * min(max(wl / w_eps, -1.0), 1.0)
            x = [sum(phi_l[i][q] * x[q] for q in range(5)) + gam_l[i][0] * tc
                 + gam_l[i][1] * dm + gam_l[i][2] * dl for i in range(5)]
        dac_prev = dac
    return command.size / (time.perf_counter() - t0)


def _python_control_rate(m, command: np.ndarray) -> float:
    """python-control's input_output_response on the same loop, linearised and lifted to Ts."""
    import control

    dt = TS / N_SUB
    p = pack_axis(m, N_SUB)
    phi = np.zeros((5, 5))
    gam = np.zeros((5, 3))
    discretize(p, 1.0, dt, phi, gam)
    c_out = np.zeros((2, 5))
    c_out[0, 1] = 1.0
    c_out[1, 0] = 1.0
    plant = control.ss(phi, gam[:, :1], c_out, np.zeros((2, 1)), dt)
    cv = control.tf2ss(control.tf([m.kp_speed + m.ki_speed * dt, -m.kp_speed], [1, -1], dt))
    inner = control.feedback(control.series(cv, plant), np.array([[1.0, 0.0]]))
    a, b = np.array(inner.A), np.array(inner.B)
    c = np.array(inner.C)[1:2, :] / (2 * math.pi / m.counts_per_rev)
    an = np.linalg.matrix_power(a, N_SUB)
    bn = sum(np.linalg.matrix_power(a, i) for i in range(N_SUB)) @ b
    lifted = control.ss(an, bn, c, np.zeros((1, 1)), TS)
    delay = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], TS)
    kp, ki, _, kf, _ = GAINS
    scale = m.w_full / m.dac_max / 2.0**m.shift
    ce = control.tf2ss(control.tf(np.array([kp + ki, -kp]) * scale, [1, -1], TS))
    cf = control.tf2ss(control.tf(np.array([kf, -kf]) * scale, [1, 0], TS))
    loop = control.series(control.parallel(ce, cf), control.feedback(
        control.series(delay, lifted), ce))
    t = np.arange(command.size) * TS
    t0 = time.perf_counter()
    control.input_output_response(loop, T=t, U=command - command[0])
    return command.size / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    parser.add_argument("--lanes", type=int, default=256)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    threads = max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS))

    m = axis_model("CSMG-04")
    traj = stroke_up_down(pulse50_to_counts_per_s(4000.0), m.stroke_counts, ts_s=TS)
    lanes = args.lanes
    cmd = np.tile(traj.command, (lanes, 1, 1))
    n = np.full(lanes, traj.n_steps)
    par = np.tile(pack_axis(m, N_SUB), (lanes, 1, 1))
    gains = np.tile(np.array(GAINS), (lanes, 1, 1))
    run_lanes(cmd[:1], n[:1], par[:1], gains[:1])  # compile / load the cache
    one = _kernel_rate(cmd, n, par, gains, 1, args.repeat)
    many = _kernel_rate(cmd, n, par, gains, threads, args.repeat) if threads > 1 else one
    short = traj.command[:2000]
    py = _python_rate(m, short)
    pc = _python_control_rate(m, traj.command)
    doc = {
        "axis_steps_per_s": many,
        "axis_steps_per_s_per_core": max(one, many / threads),
        "axis_steps_per_s_1_thread": one,
        "threads": threads,
        "lanes": lanes,
        "steps": int(traj.n_steps),
        "sub_steps": N_SUB,
        "speedup_2_vs_1_threads": many / one if threads >= 2 else None,
        "vs_pure_python": one / py,
        "vs_python_control": one / pc,
        "pure_python_steps_per_s": py,
        "python_control_steps_per_s": pc,
    }
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        for key, value in doc.items():
            print(f"{key:>28}: {value}")


if __name__ == "__main__":
    main()
