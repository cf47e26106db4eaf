"""The twin's controller laws on cases worked by hand from their definitions (docs/twin.md §1)."""

from __future__ import annotations

import numpy as np
import pytest
from test_laws_hal import CASES, _stream  # the HAL test's stream and cases

from taguchi_tune.control.gains import Gains
from taguchi_tune.errors import InputError
from taguchi_tune.plant import AxisRequest, simulate
from taguchi_tune.twin.laws import Law, apply_law

T = 1e-3


def pid(cmd: list[float], fb: list[float], **params: float) -> np.ndarray:
    return apply_law(Law("linuxcnc_pid", params), cmd, fb, T)


def test_error_is_taken_against_the_previous_target() -> None:
    # pid.c (error-previous-target, on by default): e[k] = command[k-1] - feedback[k].
    out = pid([0, 1, 2, 3], [0, 0, 0, 0], Pgain=1.0)
    assert out.tolist() == [0.0, 0.0, 1.0, 2.0]
    out = pid([0, 1, 2, 3], [0, 0, 0, 0], Pgain=1.0, error_previous_target=0.0)
    assert out.tolist() == [0.0, 1.0, 2.0, 3.0]


def test_dead_band_removes_its_width() -> None:
    kw = {"Pgain": 2.0, "deadband": 0.1, "error_previous_target": 0.0}
    assert pid([1.0, 1.0], [0.95, 0.95], **kw)[-1] == 0.0  # within: no error
    assert pid([1.0, 1.0], [0.5, 0.5], **kw)[-1] == pytest.approx(2 * (0.5 - 0.1))
    assert pid([1.0, 1.0], [1.5, 1.5], **kw)[-1] == pytest.approx(2 * (-0.5 + 0.1))


def test_integrator_limit_maxerrorI() -> None:
    # errorI += e * T, then |errorI| <= maxerrorI: 0.001, 0.002, then held at 0.002.
    out = pid([1.0] * 5, [0.0] * 5, Pgain=0.0, Igain=1.0, maxerrorI=0.002,
              error_previous_target=0.0)
    assert out == pytest.approx([0.001, 0.002, 0.002, 0.002, 0.002])
    free = pid([1.0] * 5, [0.0] * 5, Pgain=0.0, Igain=1.0, error_previous_target=0.0)
    assert free == pytest.approx([0.001, 0.002, 0.003, 0.004, 0.005])  # 0 = no limit


def test_maxoutput_zero_means_no_limit() -> None:
    kw = {"Pgain": 1e6, "error_previous_target": 0.0}
    assert pid([1.0], [0.0], **kw)[0] == 1e6
    assert pid([1.0], [0.0], maxoutput=10.0, **kw)[0] == 10.0
    assert pid([-1.0], [0.0], maxoutput=10.0, **kw)[0] == -10.0


def test_integrator_does_not_wind_up_in_the_output_limit() -> None:
    # Igain 1000, maxoutput 1: errorI 1e-3 (u = 1, in range), 2e-3 (u = 2 -> 1, limited),
    # then frozen while e pushes into the limit; a reversed error integrates at once.
    cmd = [1.0, 1.0, 1.0, 1.0, -1.0]
    out = pid(cmd, [0.0] * 5, Pgain=0.0, Igain=1000.0, maxoutput=1.0,
              error_previous_target=0.0)
    assert out == pytest.approx([1.0, 1.0, 1.0, 1.0, 1.0])
    again = apply_law(Law("linuxcnc_pid", {"Pgain": 0.0, "Igain": 1000.0, "maxoutput": 1.0,
                                           "error_previous_target": 0.0}),
                      [1.0, 1.0, 1.0, -1.0, -1.0], [0.0] * 5, T)
    # errorI: 1e-3, 2e-3, 2e-3 (frozen), 1e-3, 0: outputs 1, 1, 1, 1, 0.
    assert again == pytest.approx([1.0, 1.0, 1.0, 1.0, 0.0])


def test_feed_forwards_act_on_command_differences() -> None:
    cmd = [0.0, 0.001, 0.003, 0.006]  # velocity 1, 2, 3 per s; acceleration 1000 per s^2
    out = pid(cmd, [0.0] * 4, Pgain=0.0, FF1=1.0)
    assert out == pytest.approx([0.0, 1.0, 2.0, 3.0])
    out = pid(cmd, [0.0] * 4, Pgain=0.0, FF2=1.0)
    assert out == pytest.approx([0.0, 1000.0, 1000.0, 1000.0])


def test_mmc_filter_reproduces_the_simulator_kernel_dac_words() -> None:
    """The paper's filter replayed on the simulator's own command and encoder gives its DAC."""
    gains = Gains(kp=190.0, ki=3.0, kl=600.0, kf=1200.0, kd=40.0)
    res = simulate([AxisRequest(motor="CSMG-04", gains=gains, feedrate=4000.0, seed=3)])[0]
    law = Law("mmc", gains.as_dict())
    dac = apply_law(law, res.command, res.position, 1e-3)
    assert np.array_equal(dac, res.dac)
    assert np.ptp(res.dac) > 1000  # a real move, not a standstill


def test_pidf_hand_case() -> None:
    # Kp 2, Ki 10, Kd 0.5 with Tf 0 (pure difference / T), Kff 0.1: e = 1 constant.
    law = Law("pidf", {"Kp": 2.0, "Ki": 10.0, "Kd": 0.5, "Tf": 0.0, "Kff": 0.1})
    out = apply_law(law, [1.0, 1.0], [0.0, 0.0], T)
    # k0: e 1, I 0.01, D 0.5*(1-0)/T... with Tf = 0: D = Kd (e - e_prev) / T = 500.
    assert out[0] == pytest.approx(2.0 + 0.01 + 500.0 + 0.1 * 1.0 / T)
    assert out[1] == pytest.approx(2.0 + 0.02)
    limited = apply_law(Law("pidf", {"Kp": 2.0, "umax": 1.5}), [1.0], [0.0], T)
    assert limited[0] == 1.5


def test_unknown_law_or_parameter() -> None:
    with pytest.raises(InputError, match="unknown controller law"):
        Law("pi")
    with pytest.raises(InputError, match="unknown parameter 'Kp'"):
        Law("linuxcnc_pid", {"Kp": 1.0})


def test_limits_that_bind_in_the_stream() -> None:
    """The HAL test's cases exercise what they claim: its output limit binds."""
    cmd, fb = _stream()
    limited = apply_law(Law("linuxcnc_pid", CASES[1]), cmd, fb, 1e-3)
    assert np.max(np.abs(limited)) == pytest.approx(3.0)
    free = apply_law(Law("linuxcnc_pid", {**CASES[1], "maxoutput": 0.0}), cmd, fb, 1e-3)
    assert np.max(np.abs(free)) > 10.0
