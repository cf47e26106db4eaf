"""The twin's local discrepancy (``discrepancy = "local"``, docs/twin.md §6) against
scikit-learn's Gaussian process regression.

The correction is the median error plus a Gaussian process with a squared-exponential kernel,
its length scale and noise ratio chosen on a grid by the marginal likelihood with the signal
variance profiled out. The checks, each against scikit-learn computed independently: the
prediction is sklearn's posterior mean at the chosen kernel; the leave-one-out residuals are
those of refits without each point; the chosen grid point is the one whose likelihood,
with sklearn's optimiser fitting the signal variance, is the largest; far from every measured
gain set the correction is the median; with too few points the median alone; the
exploration bonus's standard deviation is sklearn's posterior one with the signal variance its
optimiser fits.
"""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from taguchi_tune.tuning.twin import GP_LENGTHS, GP_NOISE, LocalDiscrepancy, local_discrepancy


def _data(seed: int, n: int = 12, dim: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Gain sets in window spans around a best one, and a twin error that tilts with one gain
    and dips near a second point (what a twin's bias looks like), plus measurement noise."""
    rng = np.random.default_rng(seed)
    z = rng.normal(0.0, 0.6, (n, dim))
    err = (0.4 * z[:, 1] - 0.8 * np.exp(-2.0 * ((z - z[0]) ** 2).sum(axis=1))
           + rng.normal(0.0, 0.05, n) + 0.3)
    return z, err


def _fitted(seed: int) -> tuple[np.ndarray, LocalDiscrepancy, np.ndarray]:
    """The gain sets of :func:`_data`, the correction fitted to their errors, and the errors
    less their median (what the process models)."""
    z, err = _data(seed)
    return z, local_discrepancy(z, err), err - float(np.median(err))


def _sklearn(length: float, eta: float, z: np.ndarray, y: np.ndarray
             ) -> GaussianProcessRegressor:
    kernel = RBF(length, "fixed") + WhiteKernel(eta, "fixed")
    return GaussianProcessRegressor(kernel, optimizer=None, normalize_y=False).fit(z, y)


def _variance_fitted(length: float, eta: float, z: np.ndarray, y: np.ndarray
                     ) -> GaussianProcessRegressor:
    """sklearn's process at the kernel (length, noise ratio) with the signal variance, which
    scales both terms, fitted by its optimiser."""
    kernel = ConstantKernel(1.0, (1e-8, 1e4)) * (RBF(length, "fixed") + WhiteKernel(eta, "fixed"))
    return GaussianProcessRegressor(kernel, normalize_y=False, n_restarts_optimizer=2,
                                    random_state=0).fit(z, y)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_correction_is_sklearns_posterior_mean_at_the_chosen_kernel(seed: int) -> None:
    z, err = _data(seed)
    gp = local_discrepancy(z, err)
    assert gp.length in GP_LENGTHS and gp.eta in GP_NOISE
    median = float(np.median(err))
    ref = _sklearn(gp.length, gp.eta, z, err - median)
    q = np.vstack([z, np.random.default_rng(9).normal(0.0, 0.8, (20, z.shape[1]))])
    np.testing.assert_allclose(gp(q), median + ref.predict(q), atol=1e-9)


@pytest.mark.parametrize("seed", [0, 3])
def test_the_leave_one_out_residuals_are_those_of_refits_without_each_point(seed: int
                                                                             ) -> None:
    z, gp, r = _fitted(seed)
    for i in range(r.size):
        keep = np.arange(r.size) != i
        without = _sklearn(gp.length, gp.eta, z[keep], r[keep])
        assert gp.loo[i] == pytest.approx(r[i] - without.predict(z[i:i + 1])[0], abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_the_chosen_kernel_has_the_largest_likelihood_with_the_signal_variance_fitted(
        seed: int) -> None:
    z, gp, r = _fitted(seed)
    likelihood = {}
    for length in GP_LENGTHS:
        for eta in GP_NOISE:
            fit = _variance_fitted(length, eta, z, r)
            likelihood[(length, eta)] = fit.log_marginal_likelihood_value_
    best = max(likelihood, key=lambda k: likelihood[k])
    assert likelihood[(gp.length, gp.eta)] == pytest.approx(likelihood[best], abs=1e-6)


def test_far_from_every_measured_gain_set_the_correction_is_the_median() -> None:
    z, err = _data(5)
    gp = local_discrepancy(z, err)
    far = np.full((3, z.shape[1]), 50.0)
    np.testing.assert_allclose(gp(far), np.median(err), atol=1e-12)
    # Near the measured gain sets it follows the machine: the dip at the second point is seen.
    assert gp(z[:1])[0] < np.median(err) - 0.2


@pytest.mark.parametrize("err", [[0.4, -0.2], [0.7, 0.7, 0.7, 0.7]])
def test_too_few_or_equal_errors_give_the_median_alone(err: list[float]) -> None:
    z = np.arange(len(err) * 2, dtype=float).reshape(len(err), 2)
    gp = local_discrepancy(z, np.array(err))
    np.testing.assert_array_equal(gp(np.zeros((4, 2))), np.full(4, np.median(err)))


@pytest.mark.parametrize("seed", [0, 2, 5])
def test_the_exploration_std_is_sklearns_posterior_std_with_the_profiled_variance(
        seed: int) -> None:
    # ``explore`` ranks candidates by the corrected S/N plus a multiple of the correction's
    # posterior standard deviation: sklearn's, at the chosen kernel scaled by the signal
    # variance the likelihood profiles out (the one sklearn's optimiser fits), with the
    # noise on the measurements only (the std of the correction, not of a new measurement).
    z, gp, r = _fitted(seed)
    fitted = _variance_fitted(gp.length, gp.eta, z, r)
    assert gp.sigma2 == pytest.approx(fitted.kernel_.k1.constant_value, rel=1e-4)
    ref = GaussianProcessRegressor(ConstantKernel(gp.sigma2, "fixed") * RBF(gp.length, "fixed"),
                                   alpha=gp.sigma2 * gp.eta, optimizer=None,
                                   normalize_y=False).fit(z, r)
    q = np.vstack([z, np.random.default_rng(4).normal(0.0, 0.8, (20, z.shape[1])),
                   z[:1] + 50.0])
    _, std = ref.predict(q, return_std=True)
    np.testing.assert_allclose(gp.std(q), std, atol=1e-7)
    # Far from every measured gain set the whole prior; at one, less than it.
    assert gp.std(q[-1:])[0] == pytest.approx(np.sqrt(gp.sigma2))
    assert np.all(gp.std(z) < np.sqrt(gp.sigma2))


def test_the_exploration_std_is_zero_with_the_median_alone() -> None:
    z, err = _data(0, n=2)
    assert np.all(local_discrepancy(z, err).std(z + 1.0) == 0.0)
