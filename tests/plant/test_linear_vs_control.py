"""The kernel's loop, linearised, against python-control's discrete-time simulation.

Setup: with quantization, DAC rounding, friction, ripple, cogging, run-out, noise, offset and
all limits switched off, the kernel is a linear loop: the continuous two-mass plant with its
current lag, discretised by ZOH at the sub-step dt (``control.c2d``), under the drive's discrete
speed PI ``Kpv + Kiv·dt·z/(z-1)`` at dt; that inner loop lifted to Ts (input held for n_sub
sub-steps); a one-sample computation delay ``z^-1``; the position loop
``(KP + KI z/(z-1) + KD (1 - z^-1)) e + KF (1 - z^-1) θc`` over ``2**shift`` and the DAC scale.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg

from taguchi_tune.control import stroke_up_down
from taguchi_tune.plant import axis_model, pack_axis, run_lanes
from taguchi_tune.plant._numerics import discretize
from taguchi_tune.plant.units import pulse50_to_counts_per_s

N_SUB = 8
TS = 1e-3

LINEAR = dict(
    quantize=0.0, dac_round=0.0, fc_pos=0.0, fc_neg=0.0, cog_amp=0.0, ripple_amp=0.0,
    screw_amp=0.0, vnoise_w=0.0, enc_noise=0.0, offset_w=0.0, torque_peak=1e12,
    torque_rated=1e11, fe_limit=1e12, overspeed_w=1e12, overload_s=1e12, gravity_torque=0.0,
)


def _continuous_plant(m):
    jm, jl, k, c = m.j_motor, m.j_load, m.k_shaft, m.c_shaft
    a = np.zeros((5, 5))
    a[0, 1] = 1
    a[1, :] = [-k / jm, -(c + m.b_motor) / jm, k / jm, c / jm, 1 / jm]
    a[2, 3] = 1
    a[3, :4] = [k / jl, c / jl, -k / jl, -(c + m.b_load) / jl]
    a[4, 4] = -1 / m.tau_current
    b = np.zeros((5, 1))
    b[4, 0] = 1 / m.tau_current
    cmat = np.zeros((2, 5))
    cmat[0, 1] = 1  # motor speed, for the drive's loop
    cmat[1, 0] = 1  # motor angle, the encoder
    return control.ss(a, b, cmat, np.zeros((2, 1)))


@pytest.mark.parametrize("motor", ["CSMG-06", "CSMG-04", "CSMG-02"])
def test_discretisation_matches_c2d(motor: str) -> None:
    m = axis_model(motor)
    dt = TS / N_SUB
    phi = np.zeros((5, 5))
    gam = np.zeros((5, 3))
    discretize(pack_axis(m), 1.0, dt, phi, gam)
    ref = control.c2d(_continuous_plant(m), dt, "zoh")
    assert np.allclose(phi, ref.A, rtol=0, atol=1e-12 * np.abs(ref.A).max())
    assert np.allclose(gam[:, :1], ref.B, rtol=0, atol=1e-12 * np.abs(ref.B).max())
    # the disturbance inputs: motor-side torque enters w_m, load-side torque enters w_l
    a = np.array(_continuous_plant(m).A)
    bd = np.zeros((5, 2))
    bd[1, 0] = 1 / m.j_motor
    bd[3, 1] = 1 / (m.j_load * 2.0)
    aug = np.zeros((7, 7))
    aug[:5, :5] = a
    aug[:5, 5:] = bd
    phi2 = np.zeros((5, 5))
    gam2 = np.zeros((5, 3))
    discretize(pack_axis(m), 2.0, dt, phi2, gam2)  # load inertia doubled
    a2 = a.copy()
    a2[3, :4] /= 2.0
    aug[:5, :5] = a2
    e = scipy.linalg.expm(aug * dt)
    assert np.allclose(phi2, e[:5, :5], rtol=0, atol=1e-12 * np.abs(e).max())
    assert np.allclose(gam2[:, 1:], e[:5, 5:], rtol=0, atol=1e-12 * np.abs(e[:5, 5:]).max())


def _reference_response(m, gains, command):
    dt = TS / N_SUB
    pd = control.c2d(_continuous_plant(m), dt, "zoh")
    cv = control.tf2ss(control.tf([m.kp_speed + m.ki_speed * dt, -m.kp_speed], [1, -1], dt))
    inner = control.feedback(control.series(cv, pd), np.array([[1.0, 0.0]]))  # w_in -> [w, th]
    a, b = np.array(inner.A), np.array(inner.B)
    c = np.array(inner.C)[1:2, :] * m.counts_per_rev / (2 * math.pi)
    an = np.linalg.matrix_power(a, N_SUB)
    bn = sum(np.linalg.matrix_power(a, i) for i in range(N_SUB)) @ b
    lifted = control.ss(an, bn, c, np.zeros((1, 1)), TS)  # held w_in over a sample -> counts
    delay = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], TS)
    kp, ki, kl, kf, kd = gains
    scale = m.w_full / m.dac_max / 2.0**m.shift
    ce = control.tf2ss(control.tf(np.array([kp + ki + kd, -(kp + 2 * kd), kd]) * scale,
                                  [1, -1, 0], TS))
    cf = control.tf2ss(control.tf(np.array([kf, -kf]) * scale, [1, 0], TS))
    h = control.series(delay, lifted)
    loop = control.series(control.parallel(ce, cf), control.feedback(h, ce))
    t = np.arange(command.size) * TS
    resp = control.forced_response(loop, T=t, U=command - command[0])
    return np.asarray(resp.outputs).reshape(-1) + command[0]


@pytest.mark.parametrize("motor,gains", [
    ("CSMG-04", (80.0, 4.0, 1e12, 100.0, 0.0)),
    ("CSMG-04", (200.0, 1.0, 1e12, 1300.0, 40.0)),
    ("CSMG-06", (50.0, 3.0, 1e12, 100.0, 0.0)),
    ("CSMG-02", (60.0, 2.0, 1e12, 3.0, 10.0)),
])
def test_linear_loop_matches_python_control(motor, gains) -> None:
    m = axis_model(motor).with_overrides(**LINEAR)
    traj = stroke_up_down(pulse50_to_counts_per_s(4000.0), 8192.0, ts_s=TS, dwell_s=0.05)
    cmd = traj.command + 1000.0
    out = run_lanes(cmd[None, None, :], [cmd.size], pack_axis(m, N_SUB)[None, None, :],
                    np.array(gains)[None, None, :], ts_s=TS, n_sub=N_SUB, trace_every=1)
    ours = out.trace[0, 0, :, 0]
    ref = _reference_response(m, gains, cmd)
    assert out.status[0] == 0
    scale = np.max(np.abs(ref - cmd[0]))
    assert np.max(np.abs(ours - ref)) <= 1e-9 * scale
