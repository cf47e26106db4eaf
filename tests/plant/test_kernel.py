"""The multi-axis kernel: determinism, thread independence, coupling and segment inputs."""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.control import stroke_up_down
from taguchi_tune.errors import InputError
from taguchi_tune.plant import axis_model, pack_axis, run_lanes
from taguchi_tune.plant.units import pulse50_to_counts_per_s

GAINS = np.array([80.0, 4.0, 800.0, 100.0, 0.0])


def _batch(n_lanes: int, n_axes: int, feed: float = 4000.0, **over):
    m = axis_model("CSMG-04").with_overrides(**over) if over else axis_model("CSMG-04")
    t = stroke_up_down(pulse50_to_counts_per_s(feed), 16384.0, dwell_s=0.05)
    cmd = np.tile(t.command, (n_lanes, n_axes, 1))
    par = np.tile(pack_axis(m), (n_lanes, n_axes, 1))
    gains = np.tile(GAINS, (n_lanes, n_axes, 1))
    return cmd, np.full(n_lanes, t.n_steps), par, gains


def test_deterministic_for_a_seed_and_any_thread_count() -> None:
    cmd, n, par, g = _batch(6, 1)
    a = run_lanes(cmd, n, par, g, seeds=np.arange(6), threads=1)
    b = run_lanes(cmd, n, par, g, seeds=np.arange(6), threads=2)
    np.testing.assert_array_equal(a.log_pos, b.log_pos)
    np.testing.assert_array_equal(a.sum_sq_error, b.sum_sq_error)
    # different seeds: different noise
    assert not np.array_equal(a.log_pos[0], a.log_pos[1])
    c = run_lanes(cmd, n, par, g, seeds=np.arange(6)[::-1].copy(), threads=2)
    np.testing.assert_array_equal(c.log_pos[5], a.log_pos[0])


def test_coupled_path_equals_independent_path_without_coupling() -> None:
    cmd, n, par, g = _batch(2, 3)
    free = run_lanes(cmd, n, par, g, seeds=[3, 4])
    tiny = np.zeros((2, 1, 3, 3))
    tiny[:, :, 0, 0] = 1e-300  # forces the lock-step (coupled) code path
    forced = run_lanes(cmd, n, par, g, coupling=tiny, seeds=[3, 4])
    np.testing.assert_array_equal(free.log_pos, forced.log_pos)


def test_internal_forces_vanish_when_axes_track_alike() -> None:
    # Two identical noiseless axes with the same command deviate identically, so a spring
    # between them (K = k [[1, -1], [-1, 1]]) carries no force.
    quiet = dict(enc_noise=0.0, vnoise_w=0.0)
    cmd, n, par, g = _batch(1, 2, **quiet)
    k = 50.0 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    free = run_lanes(cmd, n, par, g)
    tied = run_lanes(cmd, n, par, g, coupling=k[None, None])
    np.testing.assert_allclose(tied.log_pos, free.log_pos, rtol=0, atol=1e-9)
    # ...but a stiffness to ground (K = k I) does load them
    grounded = run_lanes(cmd, n, par, g, coupling=(50.0 * np.eye(2))[None, None])
    assert np.max(np.abs(grounded.log_pos - free.log_pos)) > 0.5


def test_segment_inputs_act_from_their_segment_on() -> None:
    cmd, n, par, g = _batch(1, 1, enc_noise=0.0, vnoise_w=0.0)
    seg = 10
    n_seg = cmd.shape[2] // seg + 1
    base = run_lanes(cmd, n, par, g, segment_steps=seg, log_every=1,
                     inertia_scale=np.ones((1, 1, n_seg)))
    scale = np.ones((1, 1, n_seg))
    scale[..., 30:] = 4.0  # from sample 300 on, four times the load inertia
    heavy = run_lanes(cmd, n, par, g, segment_steps=seg, inertia_scale=scale, log_every=1)
    np.testing.assert_array_equal(heavy.log_pos[..., :300], base.log_pos[..., :300])
    assert np.max(np.abs(heavy.log_pos[..., 300:] - base.log_pos[..., 300:])) > 1.0
    push = np.zeros((1, 1, n_seg))
    push[..., 30:] = 0.5  # a 0.5 N·m load torque from sample 300 on
    pushed = run_lanes(cmd, n, par, g, segment_steps=seg, ext_torque=push, log_every=1)
    np.testing.assert_array_equal(pushed.log_pos[..., :300], base.log_pos[..., :300])
    assert np.max(pushed.log_pos[..., 300:] - base.log_pos[..., 300:]) > 1.0


def test_a_trip_of_one_axis_ends_its_lane_only() -> None:
    cmd, n, par, g = _batch(2, 2)
    g = g.copy()
    g[0, 1, 0] = -50.0  # lane 0, axis 1 unstable
    out = run_lanes(cmd, n, par, g)
    assert out.status_name(0) == "following_error" and out.trip_axis[0] == 1
    assert out.status[1] == 0 and out.trip_step[1] == -1
    last = out.trip_step[0]
    assert out.n_samples[0, 0] == out.n_samples[0, 1] == last + 1
    assert np.all(np.isnan(out.log_pos[0, :, last // 50 + 1:]))


def test_bad_shapes_and_values_are_input_errors() -> None:
    cmd, n, par, g = _batch(1, 1)
    with pytest.raises(InputError, match="params"):
        run_lanes(cmd, n, par[..., :-1], g)
    with pytest.raises(InputError, match="ts_s"):
        run_lanes(cmd, n, par, g, ts_s=0.0)
    bad = par.copy()
    bad[..., 1] = -1.0
    with pytest.raises(InputError, match="j_load"):
        run_lanes(cmd, n, bad, g)
    cmd2, n2, par2, g2 = _batch(1, 2)
    with pytest.raises(InputError, match="symmetric"):
        run_lanes(cmd2, n2, par2, g2, coupling=np.array([[[[1.0, 2.0], [0.0, 1.0]]]]))
    cmd17, n17, par17, g17 = _batch(1, 17)
    with pytest.raises(InputError, match="at most 16 axes"):
        run_lanes(cmd17, n17, par17, g17)


def test_a_lane_gives_the_same_bits_alone_and_in_a_block_that_refills_and_shrinks() -> None:
    # 40 lanes on one thread: blocks of 16 columns refill as lanes trip or end (different
    # lengths, unstable gains), then shrink; every lane's outputs must be the ones it has run
    # alone, whatever its neighbours did.
    rng = np.random.default_rng(3)
    cmd, n, par, g = _batch(40, 1)
    g = g.copy()
    g[:, 0, 0] = rng.uniform(30.0, 1500.0, 40)  # many of these trip, at different samples
    n = rng.integers(200, cmd.shape[2] + 1, 40)
    seeds = rng.integers(0, 1 << 30, 40)
    batch = run_lanes(cmd, n, par, g, seeds=seeds, threads=1, trace_every=1)
    assert 0 < np.count_nonzero(batch.status) < 40
    for lane in (0, 7, 16, 17, 31, 39):
        alone = run_lanes(cmd[lane:lane + 1], n[lane:lane + 1], par[lane:lane + 1],
                          g[lane:lane + 1], seeds=seeds[lane:lane + 1], threads=1,
                          trace_every=1)
        np.testing.assert_array_equal(alone.trace[0], batch.trace[lane])
        np.testing.assert_array_equal(alone.log_load[0], batch.log_load[lane])
        np.testing.assert_array_equal(alone.sum_sq_error[0], batch.sum_sq_error[lane])
        assert alone.trip_step[0] == batch.trip_step[lane]


def test_lanes_sharing_a_path_table_equal_lanes_with_their_own_copies() -> None:
    # Two paths (two strokes), five lanes: tables=[0, 1, 0, 1, 1] must give exactly what five
    # private copies of the same inputs give, for any thread count.
    cmd_a, n_a, par, g = _batch(5, 2, feed=4000.0)
    cmd_b, n_b, _, _ = _batch(1, 2, feed=1350.0)
    n_max = max(cmd_a.shape[2], cmd_b.shape[2])
    paths = np.zeros((2, 2, n_max))
    paths[0, :, : cmd_a.shape[2]] = cmd_a[0]
    paths[1, :, : cmd_b.shape[2]] = cmd_b[0]
    paths[0, :, cmd_a.shape[2]:] = cmd_a[0, :, -1:]
    paths[1, :, cmd_b.shape[2]:] = cmd_b[0, :, -1:]
    tables = np.array([0, 1, 0, 1, 1])
    steps = np.where(tables == 0, n_a[0], n_b[0])
    k = 5.0 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    push = np.full((2, 2, 1), 0.1)
    shared = run_lanes(paths, steps, par, g, tables=tables, seeds=np.arange(5),
                       coupling=np.stack([k, 2 * k])[:, None], ext_torque=push, threads=2)
    private = run_lanes(paths[tables], steps, par, g, seeds=np.arange(5),
                        coupling=np.stack([k, 2 * k])[tables][:, None], ext_torque=push[tables],
                        threads=1)
    np.testing.assert_array_equal(shared.log_pos, private.log_pos)
    np.testing.assert_array_equal(shared.sum_sq_error, private.sum_sq_error)
    with pytest.raises(InputError, match="tables"):
        run_lanes(paths, steps, par, g, tables=[0, 1, 2, 0, 0])


def test_more_threads_than_lanes_is_fine() -> None:
    cmd, n, par, g = _batch(2, 1)
    a = run_lanes(cmd, n, par, g, seeds=[1, 2], threads=1)
    b = run_lanes(cmd, n, par, g, seeds=[1, 2], threads=16)
    np.testing.assert_array_equal(a.log_pos, b.log_pos)


def test_coupled_axes_settle_where_the_springs_balance() -> None:
    # Two noiseless, frictionless axes holding still, a 0.3 N·m load torque on axis 0 only,
    # coupled by K = k [[1, -1], [-1, 1]]. The integrators put the motors on their commands,
    # so the loads settle where shaft springs and coupling balance the torque:
    # (k_shaft I + K) d = ext (d: load deviations, rad). Statics, independent of how often the
    # kernel evaluates the coupling.
    quiet = dict(enc_noise=0.0, vnoise_w=0.0, fc_pos=0.0, fc_neg=0.0, ripple_amp=0.0,
                 cog_amp=0.0, screw_amp=0.0, offset_w=0.0, quantize=0.0, dac_round=0.0)
    m = axis_model("CSMG-04").with_overrides(**quiet)
    n = 3000
    cmd = np.full((1, 2, n), 1000.0)
    par = np.tile(pack_axis(m), (1, 2, 1))
    g = np.tile(np.array([80.0, 4.0, 1e9, 0.0, 0.0]), (1, 2, 1))
    ext = np.array([0.3, 0.0])
    k = 2.0 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    out = run_lanes(cmd, [n], par, g, ext_torque=ext[None, :, None], coupling=k[None, None],
                    coupling_damping=(0.002 * k)[None, None], log_every=1)
    d = np.linalg.solve(m.k_shaft * np.eye(2) + k, ext)  # rad at the motor shaft
    counts = d * m.counts_per_rev / (2 * np.pi)
    np.testing.assert_allclose(out.log_load[0, :, -1] - 1000.0, counts, rtol=1e-3)
    assert counts[1] > 0.1 * counts[0]  # the coupling really carries part of the load


def test_a_coupling_too_stiff_for_the_sample_rate_is_refused() -> None:
    # Held over a 1 ms sample, a spring with (omega ts)^2 = K ts^2 / J_load above ~1 diverges;
    # run_lanes says so instead of returning a numerical overspeed trip.
    cmd, n, par, g = _batch(1, 2)
    j_load = axis_model("CSMG-04").j_load
    ok = 0.5 * j_load / 1e-6 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    run_lanes(cmd, n, par, g, coupling=ok[None, None])
    with pytest.raises(InputError, match="too stiff"):
        run_lanes(cmd, n, par, g, coupling=4.0 * ok[None, None])


def test_plant_matrices_reused_across_calls_give_the_kernels_own_bits() -> None:
    # Lanes on one path with equal parameters share plant matrices computed outside the kernel
    # and kept for the next call; lanes of their own discretise inside it. Both, and a second
    # call that finds the kept matrices, give the same bits; another inertia schedule is a miss.
    from taguchi_tune.plant import _lanes

    cmd, n, par, g = _batch(3, 2)
    n_seg = (cmd.shape[2] - 1) // 10 + 1
    inertia = np.ones((1, 2, n_seg))
    inertia[0, :, n_seg // 3:] = 1.3
    inertia[0, 1, 2 * n_seg // 3:] = 1.7
    tables = np.zeros(3, dtype=np.int64)
    _lanes._SEGMENT_PLANTS.clear()
    first = run_lanes(cmd[:1], n, par, g, tables=tables, inertia_scale=inertia, seeds=[1, 2, 3])
    assert len(_lanes._SEGMENT_PLANTS) == 1
    again = run_lanes(cmd[:1], n, par, g, tables=tables, inertia_scale=inertia, seeds=[1, 2, 3])
    own = run_lanes(cmd, n, par, g, inertia_scale=np.repeat(inertia, 3, 0), seeds=[1, 2, 3])
    for other in (again, own):
        np.testing.assert_array_equal(first.log_pos, other.log_pos)
        np.testing.assert_array_equal(first.sum_sq_error, other.sum_sq_error)
    heavier = inertia.copy()
    heavier[0, 0, -1] = 2.0
    run_lanes(cmd[:1], n, par, g, tables=tables, inertia_scale=heavier, seeds=[1, 2, 3])
    assert len(_lanes._SEGMENT_PLANTS) == 2
