"""The compiled forward kinematics of the contour error: bit for bit the numpy Gauss-Newton.

``forward_nose`` is checked against ``forward_kinematics_array`` (the numpy implementation it
replaced in the contour error, kept as the public reference), bit for bit, on the joints of
real machine runs (Design of Experiment II gains, a tripping run, the disconnected machine)
and on random poses with following errors of every size up to far beyond any real one.
"""

import numpy as np
import pytest

from taguchi_tune.control import Gains
from taguchi_tune.plant.eclipse import (
    EclipseGeometry,
    MachineRequest,
    Pose,
    _contour,
    forward_kinematics_array,
    inverse_kinematics_array,
    simulate_machine,
    table1_gains,
)
from taguchi_tune.plant.eclipse._forward import forward_nose

GEOM = EclipseGeometry()


def _reference(joints, initial):
    return forward_kinematics_array(joints, GEOM, initial=initial, tol=0.0, max_iter=3)[:, :3]


@pytest.fixture(scope="module")
def machine_calls():
    """Every (joints, initial poses) the contour error of a few machine runs asks for."""
    calls = []
    original = _contour.forward_nose

    def record(actuated, initial, geometry, iterations=3):
        calls.append((actuated.copy(), initial.copy()))
        return original(actuated, initial, geometry, iterations)

    base = table1_gains()
    def scaled(f):
        return {a: Gains(kp=g.kp * f, ki=g.ki * f, kl=g.kl, kf=g.kf) for a, g in base.items()}

    # Table 1's gains, four times stiffer, eight times (it trips: vibration), disconnected.
    requests = [MachineRequest(base, 2.4, seed=1), MachineRequest(scaled(4.0), 2.4, seed=2),
                MachineRequest(scaled(8.0), 2.4, seed=2),
                MachineRequest(base, 2.4, connected=False, seed=3)]
    _contour.forward_nose = record
    try:
        results = simulate_machine(requests, threads=2)
    finally:
        _contour.forward_nose = original
    return calls, results


def test_bit_identical_on_machine_runs(machine_calls):
    calls, results = machine_calls
    assert sum(c[0].shape[0] for c in calls) > 200
    for joints, initial in calls:
        # The runs' following errors move the nose off its command: the check is not trivial.
        assert np.max(np.abs(_reference(joints, initial) - initial[:, :3])) > 1e-4
        np.testing.assert_array_equal(forward_nose(joints, initial, GEOM),
                                      _reference(joints, initial))
    assert [r.ok for r in results] == [True, True, False, True]
    assert all(np.all(np.isfinite(r.contour_error_mm)) for r in results)


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 0.05])
def test_bit_identical_on_random_poses(scale):
    rng = np.random.default_rng(int(scale * 1e6) + 7)
    n = 400
    poses = np.column_stack([
        rng.uniform(-90, 10, n), rng.uniform(-40, 40, n), rng.uniform(350, 480, n),
        np.radians(rng.uniform(0, 90, n)), np.radians(rng.uniform(-8, 8, n)),
        np.radians(rng.uniform(-15, 15, n)),
    ])
    joints = inverse_kinematics_array(poses, GEOM)[:, :8]
    # Following errors: rad on the columns and links, mm on the carriages, relative size scale.
    joints = joints * (1.0 + scale * rng.standard_normal(joints.shape))
    for iterations in (1, 3, 5):
        expected = forward_kinematics_array(joints, GEOM, initial=poses, tol=0.0,
                                            max_iter=iterations)[:, :3]
        np.testing.assert_array_equal(forward_nose(joints, poses, GEOM, iterations), expected)


def test_points_independent_of_their_batch():
    pose = Pose(-25.0, 0.0, 425.0, tilt_deg=90.0).as_array()[None]
    poses = np.repeat(pose, 5, axis=0)
    joints = inverse_kinematics_array(poses, GEOM)[:, :8] + 1e-3 * np.arange(5)[:, None]
    whole = forward_nose(joints, poses, GEOM)
    for i in range(5):
        np.testing.assert_array_equal(forward_nose(joints[i:i + 1], poses[i:i + 1], GEOM),
                                      whole[i:i + 1])
