"""Peer strategies: the optimisers a user would pick instead of Taguchi (docs/campaigns.md).

Every peer is a :class:`~taguchi_tune.tuning.base.Strategy` of the same engine, so it runs with
the same store, resume, report, bounds, safety limits and trip handling as the Taguchi strategy:

``random``
    Uniform random search in the box (``batch`` candidates per batch).
``nelder-mead``
    :func:`scipy.optimize.minimize` (``method="Nelder-Mead"``, bounded) from the study's
    starting gains, initial simplex one first-window span per factor; restarted from the best
    point with a halved simplex when it converges before the budget is spent.
``optuna``
    Optuna's samplers, ``sampler = "tpe"`` (multivariate TPE) or ``"cmaes"`` (CMA-ES from the
    starting gains), or ``"gp"``: Gaussian-process regression with expected improvement on
    scikit-learn (Optuna's own ``GPSampler`` needs PyTorch, which the locked environment does
    not carry).

Purity (the protocol's contract): a peer derives everything from the history. Optuna's samplers
are *replayed*: a fresh seeded study asks, and is told the stored result of, every trial in the
history in order, then asks once more; Nelder-Mead re-runs the deterministic simplex, answering
from the history, until it asks for a point not measured yet. Random numbers come from
``numpy.random.default_rng([seed, len(history.batches)])``. A resumed campaign therefore asks
exactly what an uninterrupted one would.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from taguchi_tune.errors import InputError
from taguchi_tune.tuning import _search
from taguchi_tune.tuning._search import (
    Box,
    PeerOptions,
    best_measured,
    evaluations,
    spent,
)
from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    Gains,
    History,
    Measurement,
    Proposal,
    Stop,
    Strategy,
)
from taguchi_tune.tuning.registry import StudyContext, register
from taguchi_tune.tuning.windows import Window

__all__ = ["PeerStrategy", "RandomStrategy", "NelderMeadStrategy", "OptunaStrategy",
           "GPStrategy", "RandomOptions", "NelderMeadOptions", "GPOptions", "OptunaOptions"]

Slot = tuple[str, str]


Key = tuple[tuple[str, str, float], ...]

_KEYS: dict[int, tuple[Gains, Key]] = {}


def _key(gains: Gains) -> Key:
    return tuple((a, g, float(v)) for a in sorted(gains) for g, v in sorted(gains[a].items()))


def _measured_key(gains: Gains) -> Key:
    """:func:`_key` of a measured candidate's gains, kept by identity (docs/campaigns.md).

    Every proposal re-reads the history's gain sets; a candidate's gains are never changed
    once measured (:class:`~taguchi_tune.tuning.base.Candidate` is frozen and nothing edits
    its dictionary), so the key is kept with a reference to the dictionary it belongs to.
    """
    if not _search.MEMOISE:
        return _key(gains)
    hit = _KEYS.get(id(gains))
    if hit is not None and hit[0] is gains:
        return hit[1]
    key = _key(gains)
    if len(_KEYS) >= 1 << 16:
        _KEYS.clear()
    _KEYS[id(gains)] = (gains, key)
    return key


class PeerStrategy(Strategy):
    """What the peers share: a box, a budget, one batch of trials at a time, best measured.

    Parameters
    ----------
    windows
        First window of every slot (the slots, their bounds and grid, the scale of steps).
    options
        :class:`~taguchi_tune.tuning._search.PeerOptions`.
    seed
        Seed of the strategy's random numbers.
    label
        Prefix of batch names (``"DOE-I M5"``).
    """

    name = "peer"

    def __init__(self, windows: Mapping[Slot, Window], options: PeerOptions | None = None,
                 seed: int = 0, label: str = "") -> None:
        self.options = options or PeerOptions()
        self.box = Box(windows, self.options.bounds)
        self.seed = int(seed)
        self.label = label

    def _ask(self, history: History, room: int) -> list[Gains] | str:
        """Up to ``room`` gain sets to measure next, or why the search is over."""
        raise NotImplementedError

    def propose(self, history: History) -> Proposal:
        """The next trials (or stop when the budget is spent or the search converged)."""
        spec = history.spec
        n = len(spec.noise_levels)
        room = (self.options.budget - spent(history)) // n
        if room < 1:
            return Proposal(Stop(f"budget of {self.options.budget} experiments spent"))
        asked = self._ask(history, room)
        if isinstance(asked, str):
            return Proposal(Stop(asked))
        t = len(history.batches) + 1
        key = f"{spec.key}/t{t}"
        candidates = tuple(Candidate(g, f"c{i + 1}" if len(asked) > 1 else "")
                           for i, g in enumerate(asked[:room]))
        return Proposal(Batch("trial", f"{self.label} trial {t}".strip(), key, candidates,
                              {"strategy": self.name, "trial": t}))

    def result(self, history: History) -> Measurement:
        """The best fully measured gain set (never an unmeasured prediction)."""
        return best_measured(history)

    def summary(self, history: History) -> dict[str, Any]:
        """Trials and experiments spent."""
        return {"strategy": self.name, "trials": sum(len(m.batch.candidates)
                                                     for m in history.batches),
                "experiments": spent(history)}


class RandomStrategy(PeerStrategy):
    """Uniform random search in the box, ``batch`` candidates per batch."""

    name = "random"

    def __init__(self, windows: Mapping[Slot, Window], options: PeerOptions | None = None,
                 seed: int = 0, label: str = "", batch: int = 10) -> None:
        super().__init__(windows, options, seed, label)
        self.batch = batch

    def _ask(self, history: History, room: int) -> list[Gains] | str:
        rng = np.random.default_rng([self.seed, len(history.batches)])
        u = rng.random((min(room, self.batch), self.box.dim))
        return [self.box.gains(p, history.start.gains) for p in u]


class _Ask(Exception):
    def __init__(self, gains: Gains) -> None:
        self.gains = gains


class NelderMeadStrategy(PeerStrategy):
    """Bounded Nelder-Mead (:func:`scipy.optimize.minimize`) replayed from the history.

    Parameters
    ----------
    restarts
        Restarts from the best point (simplex halved each time) when the simplex converges.
    """

    name = "nelder-mead"

    def __init__(self, windows: Mapping[Slot, Window], options: PeerOptions | None = None,
                 seed: int = 0, label: str = "", restarts: int = 8) -> None:
        super().__init__(windows, options, seed, label)
        self.restarts = restarts
        self._points: dict[tuple[Key, bytes], tuple[Gains, Key]] = {}

    def _ask(self, history: History, room: int) -> list[Gains] | str:
        from scipy.optimize import minimize

        known = {_measured_key(e.gains): e.value for e in evaluations(history)}
        base = history.start.gains
        box = self.box
        points = self._points if _search.MEMOISE else {}
        home = _key(base)

        def f(u: np.ndarray) -> float:
            # The replay asks the same points again at every proposal: the gains (and key) of
            # a point depend only on its coordinates and the starting gains, so they are kept.
            at = (home, np.asarray(u, dtype=float).tobytes())
            hit = points.get(at)
            if hit is None:
                gains = box.gains(u, base)
                hit = (gains, _key(gains))
                if len(points) >= 1 << 16:
                    points.clear()
                points[at] = hit
            if hit[1] not in known:
                raise _Ask({a: dict(g) for a, g in hit[0].items()})
            return -known[hit[1]]

        x0 = np.clip(box.point(base), 0.0, 1.0)
        scale = 1.0
        for _ in range(self.restarts + 1):
            simplex = [x0]
            for i in range(box.dim):
                step = min(scale * box.step[i], 0.5)
                v = x0.copy()
                v[i] = v[i] + step if v[i] + step <= 1.0 else v[i] - step
                simplex.append(v)
            try:
                res = minimize(f, x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * box.dim,
                               options={"initial_simplex": np.array(simplex), "xatol": 1e-4,
                                        "fatol": 1e-3, "maxfev": 100_000,
                                        "adaptive": box.dim > 4})
            except _Ask as ask:
                return [ask.gains]
            x0 = np.clip(np.asarray(res.x, dtype=float), 0.0, 1.0)
            scale /= 2.0
        return f"the simplex converged {self.restarts + 1} times on measured points"


def _matern_kernel(theta: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``C * Matern(l, nu=2.5) + White`` on ``x`` and its gradient in log-hyperparameters.

    The same arithmetic as scikit-learn's kernels (``ConstantKernel * Matern + WhiteKernel``,
    anisotropic, every hyperparameter free) at ``theta = log([C, l_1 .. l_d, noise])``, in
    the same order, so the same bits, without their per-call parameter bookkeeping
    (``get_params`` and ``hyperparameters`` by introspection), which was half of a Design of
    Experiment I fit (docs/benchmarks.md, "The comparison study").
    """
    from scipy.spatial.distance import pdist, squareform

    n, d = x.shape
    constant = np.exp(theta[0])
    length_scale = np.squeeze(np.exp(theta[1:1 + d])).astype(float)
    noise = np.exp(theta[1 + d])
    dists = pdist(x / length_scale, metric="euclidean")
    k = dists * math.sqrt(5)
    k = (1.0 + k + k**2 / 3.0) * np.exp(-k)
    k = squareform(k)
    np.fill_diagonal(k, 1)
    dd = (x[:, np.newaxis, :] - x[np.newaxis, :, :]) ** 2 / (length_scale**2)
    tmp = np.sqrt(5 * dd.sum(-1))[..., np.newaxis]
    # scikit-learn stacks [C * K_m, dK_m * C, White] with np.dstack of full arrays; each
    # element is one product either way (C * x == full(C) * x, bit for bit), so the blocks
    # are written into one C-ordered array of the same shape instead.
    gradient = np.empty((n, n, d + 2))
    gradient[:, :, 0] = constant * k
    block = gradient[:, :, 1:d + 1]
    np.multiply(5.0 / 3.0, dd, out=block)
    block *= tmp + 1
    block *= np.exp(-tmp)
    block *= constant
    gradient[:, :, d + 1] = noise * np.eye(n)
    white = noise * np.eye(n)
    return constant * k + white, gradient


def _regressor(kernel: Any, **options: Any) -> Any:
    """A scikit-learn Gaussian-process regressor whose likelihood fit uses :func:`_matern_kernel`.

    Only the likelihood and its gradient at a trial ``theta`` (what the optimiser calls) take
    the short path, and only for the kernel :class:`GPStrategy` builds; everything else is
    scikit-learn's own. The rest of the likelihood is scikit-learn's code, step for step.
    """
    from scipy.linalg import cho_solve, cholesky
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, Product, Sum, WhiteKernel

    class Regressor(GaussianProcessRegressor):
        def log_marginal_likelihood(self, theta: Any = None, eval_gradient: bool = False,
                                    clone_kernel: bool = True) -> Any:
            kern = self.kernel_
            x = self.X_train_
            if not (eval_gradient and theta is not None and isinstance(kern, Sum)
                    and isinstance(kern.k1, Product) and isinstance(kern.k2, WhiteKernel)
                    and isinstance(kern.k1.k1, ConstantKernel)
                    and isinstance(kern.k1.k2, Matern) and kern.k1.k2.nu == 2.5
                    and np.ndim(x) == 2 and x.shape[1] > 1
                    and np.size(kern.k1.k2.length_scale) == x.shape[1]
                    and len(theta) == x.shape[1] + 2):
                return super().log_marginal_likelihood(theta, eval_gradient, clone_kernel)
            # With clone_kernel=False scikit-learn also sets kern.theta to the trial point;
            # its fit overwrites it with the optimum before anything reads it, so that (the
            # costly part) is skipped.
            k, k_gradient = _matern_kernel(np.asarray(theta), x)
            k[np.diag_indices_from(k)] += self.alpha
            try:
                chol = cholesky(k, lower=True, check_finite=False)
            except np.linalg.LinAlgError:
                return -np.inf, np.zeros_like(theta)
            y_train = self.y_train_
            if y_train.ndim == 1:
                y_train = y_train[:, np.newaxis]
            alpha = cho_solve((chol, True), y_train, check_finite=False)
            dims = -0.5 * np.einsum("ik,ik->k", y_train, alpha)
            dims -= np.log(np.diag(chol)).sum()
            dims -= k.shape[0] / 2 * np.log(2 * np.pi)
            inner = np.einsum("ik,jk->ijk", alpha, alpha)
            k_inv = cho_solve((chol, True), np.eye(k.shape[0]), check_finite=False)
            inner -= k_inv[..., np.newaxis]
            gradient = 0.5 * np.einsum("ijl,jik->kl", inner, k_gradient)
            return dims.sum(axis=-1), gradient.sum(axis=-1)

    return Regressor(kernel, **options)


class GPStrategy(PeerStrategy):
    """Gaussian-process Bayesian optimisation (expected improvement) on scikit-learn.

    ``n_startup`` points of a scrambled Sobol sequence (the starting gains count as one), then
    each trial maximises expected improvement over random and local candidates.

    The kernel's hyperparameters (length scales, amplitude, noise) are fitted by maximum
    likelihood at every trial up to ``refit_all_until`` evaluations, and from then on every
    ``refit_every`` evaluations (the model itself is refitted to all data at every trial with
    the last hyperparameters). A 32-gain likelihood fit on 160 points takes seconds here, one
    per trial would take the joint Design of Experiment II's 164 trials past an hour; periodic
    refits are what practical Bayesian-optimisation codes do at that size. Deterministic: the
    hyperparameters of a trial depend only on the evaluations before it, and the linear algebra
    runs on one BLAS thread (as in a study's Dask worker), so the same bits on any machine with
    the locked libraries (docs/benchmarks.md, "The comparison study").
    """

    name = "gp"

    def __init__(self, windows: Mapping[Slot, Window], options: PeerOptions | None = None,
                 seed: int = 0, label: str = "", n_startup: int = 8,
                 refit_all_until: int = 60, refit_every: int = 10) -> None:
        super().__init__(windows, options, seed, label)
        self.n_startup = n_startup
        self.refit_all_until = refit_all_until
        self.refit_every = max(int(refit_every), 1)
        self._kernels: dict[tuple[int, bytes, bytes], Any] = {}

    def _fitted_kernel(self, x: np.ndarray, y: np.ndarray) -> Any:
        """Maximum-likelihood kernel on the first ``n`` evaluations, ``n`` as the schedule says."""
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        n = len(y)
        if n > self.refit_all_until:
            n = self.refit_all_until + (n - self.refit_all_until) // self.refit_every \
                * self.refit_every
        key = (n, x[:n].tobytes(), y[:n].tobytes())  # the data, not the count: stays pure
        if key not in self._kernels or not _search.MEMOISE:
            kernel = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
                length_scale=np.full(self.box.dim, 0.2), length_scale_bounds=(1e-3, 10.0),
                nu=2.5) + WhiteKernel(1e-2, (1e-6, 1.0))
            gp = _regressor(kernel, normalize_y=True, n_restarts_optimizer=2,
                            random_state=self.seed)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gp.fit(x[:n], y[:n])
            self._kernels[key] = gp.kernel_
        return self._kernels[key]

    def _ask(self, history: History, room: int) -> list[Gains] | str:
        from scipy.stats import qmc

        n = len(history.batches)
        if n + 1 < self.n_startup:
            sobol = qmc.Sobol(self.box.dim, scramble=True, seed=self.seed)
            points = sobol.random(self.n_startup)
            return [self.box.gains(points[n], history.start.gains)]
        evals = evaluations(history)
        from threadpoolctl import threadpool_limits

        # One BLAS thread, as in a study's Dask worker (its nanny sets OPENBLAS_NUM_THREADS=1):
        # at a few hundred points OpenBLAS's threads cost 3-4x the CPU of one and save no wall
        # time, and its threaded routines can round differently, so with one thread everywhere
        # the proposals no longer depend on the machine's cores (docs/benchmarks.md).
        with threadpool_limits(limits=1, user_api="blas"):
            return self._acquire(evals, history, n)

    def _acquire(self, evals: list[Any], history: History, n: int) -> list[Gains] | str:
        """The unmeasured candidate of highest expected improvement."""
        from scipy.stats import norm
        from sklearn.gaussian_process import GaussianProcessRegressor

        base = history.start.gains
        known = {_measured_key(e.gains) for e in evals}
        x = np.clip(np.array([self.box.point(e.gains) for e in evals]), 0.0, 1.0)
        y = np.array([e.value for e in evals])
        gp = GaussianProcessRegressor(self._fitted_kernel(x, y), normalize_y=True,
                                      optimizer=None)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gp.fit(x, y)
        rng = np.random.default_rng([self.seed, n])
        best = x[int(np.argmax(y))]
        pool = np.vstack([rng.random((2048, self.box.dim)),
                          np.clip(best + rng.normal(0.0, 0.05, (512, self.box.dim)), 0, 1)])
        mu, sd = gp.predict(pool, return_std=True)
        sd = np.maximum(sd, 1e-9)
        z = (mu - y.max() - 0.01) / sd
        ei = (mu - y.max() - 0.01) * norm.cdf(z) + sd * norm.pdf(z)
        for i in np.argsort(-ei, kind="stable"):
            gains = self.box.gains(pool[i], base)
            if _key(gains) not in known:
                return [gains]
        return "every candidate of the acquisition was measured already"


class OptunaStrategy(PeerStrategy):
    """Optuna's TPE or CMA-ES sampler, replayed from the history (one trial per batch).

    Parameters
    ----------
    sampler
        ``"tpe"`` (multivariate TPE, 10 random startup trials) or ``"cmaes"`` (CMA-ES with
        its mean at the starting gains).
    """

    name = "optuna"

    def __init__(self, windows: Mapping[Slot, Window], options: PeerOptions | None = None,
                 seed: int = 0, label: str = "", sampler: str = "tpe") -> None:
        super().__init__(windows, options, seed, label)
        if sampler not in ("tpe", "cmaes"):
            raise InputError(f"optuna sampler must be tpe, cmaes or gp, got {sampler!r}")
        self.sampler = sampler
        self._live: tuple[Any, list[tuple[Any, float]], Any] | None = None

    def _distributions(self) -> dict[str, Any]:
        from optuna.distributions import FloatDistribution, IntDistribution

        out: dict[str, Any] = {}
        for i, (a, g) in enumerate(self.box.slots):
            lo, hi = self.box.low[i], self.box.high[i]
            out[f"{a}.{g}"] = (IntDistribution(int(np.ceil(lo)), int(np.floor(hi)))
                               if self.box.factors[(a, g)].integer
                               else FloatDistribution(float(lo), float(hi)))
        return out

    def _new_study(self, history: History) -> Any:
        import optuna

        optuna.logging.set_verbosity(logging.WARNING)
        base = history.start.gains
        params = {f"{a}.{g}": base[a][g] for a, g in self.box.slots}
        inside = all(self.box.low[i] <= base[a][g] <= self.box.high[i]
                     for i, (a, g) in enumerate(self.box.slots))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if self.sampler == "tpe":
                sampler: Any = optuna.samplers.TPESampler(seed=self.seed, multivariate=True,
                                                          n_startup_trials=10)
            else:
                sampler = optuna.samplers.CmaEsSampler(
                    seed=self.seed, x0=params if inside else None, n_startup_trials=1,
                    warn_independent_sampling=False)
            study = optuna.create_study(direction="maximize", sampler=sampler)
        if inside:
            dists = self._distributions()
            study.add_trial(optuna.trial.create_trial(
                params=self._typed(params), distributions=dists,
                value=evaluations(history)[0].value))
        return study

    def _typed(self, params: Mapping[str, float]) -> dict[str, Any]:
        """Optuna's parameter values: ``int`` for integer gains."""
        return {f"{a}.{g}": (int(params[f"{a}.{g}"]) if self.box.factors[(a, g)].integer
                             else float(params[f"{a}.{g}"])) for a, g in self.box.slots}

    def _trial_gains(self, trial: Any, base: Gains) -> Gains:
        gains = {a: dict(g) for a, g in base.items()}
        for i, (a, g) in enumerate(self.box.slots):
            v = float(trial.params[f"{a}.{g}"])
            f = self.box.factors[(a, g)]
            gains[a][g] = float(min(max(f.clip(v), self.box.low[i]), self.box.high[i]))
        return gains

    def _ask(self, history: History, room: int) -> list[Gains] | str:
        base = history.start.gains
        told = [(_measured_key(e.gains), e.value) for e in evaluations(history)[1:]]
        dists = self._distributions()
        live = self._live if _search.MEMOISE else None
        # The live study is a cache of the replay, used only when it told a prefix of this
        # history and holds the trial asked next: the same asks and tells as a fresh replay.
        if live is not None and told[:len(live[1])] == live[1]:
            study, done, pending = live[0], list(live[1]), live[2]
            if len(told) == len(done):
                return [self._trial_gains(pending, base)]
        else:
            study, done, pending = self._new_study(history), [], None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for k, value in told[len(done):]:
                trial = pending if pending is not None else study.ask(dists)
                pending = None
                if _key(self._trial_gains(trial, base)) != k:
                    # A history from other settings: tell what was measured, as a new trial.
                    import optuna

                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                    params = {f"{a}.{g}": v for a, g, v in k if f"{a}.{g}" in dists}
                    study.add_trial(optuna.trial.create_trial(params=self._typed(params),
                                                              distributions=dists, value=value))
                else:
                    study.tell(trial, value)
                done.append((k, value))
            trial = study.ask(dists)
        self._live = (study, done, trial)
        return [self._trial_gains(trial, base)]


class RandomOptions(PeerOptions):
    """``random``: :class:`PeerOptions` and ``batch``, the candidates per batch."""

    batch: int = Field(default=10, ge=1)


class NelderMeadOptions(PeerOptions):
    """``nelder-mead``: :class:`PeerOptions` and ``restarts`` from the best point."""

    restarts: int = Field(default=8, ge=0)


class GPOptions(PeerOptions):
    """``gp``: :class:`PeerOptions` and ``n_startup``, the Sobol points before the model."""

    n_startup: int = Field(default=8, ge=1)


class OptunaOptions(PeerOptions):
    """``optuna``: :class:`PeerOptions`, ``sampler`` and (for ``sampler = "gp"``) ``n_startup``."""

    sampler: Literal["tpe", "cmaes", "gp"] = "tpe"
    n_startup: int | None = Field(default=None, ge=1)

    @model_validator(mode="after")
    def _startup_for_gp(self) -> OptunaOptions:
        if self.n_startup is not None and self.sampler != "gp":
            raise ValueError("n_startup applies to sampler gp only")
        return self


def _build_random(options: RandomOptions, context: StudyContext) -> Strategy:
    return RandomStrategy(context.windows, options, context.seed, context.label,
                          batch=options.batch)


def _build_nelder_mead(options: NelderMeadOptions, context: StudyContext) -> Strategy:
    return NelderMeadStrategy(context.windows, options, context.seed, context.label,
                              restarts=options.restarts)


def _build_gp(options: GPOptions, context: StudyContext) -> Strategy:
    return GPStrategy(context.windows, options, context.seed, context.label,
                      n_startup=options.n_startup)


def _build_optuna(options: OptunaOptions, context: StudyContext) -> Strategy:
    if options.sampler == "gp":
        return GPStrategy(context.windows, options, context.seed, context.label,
                          n_startup=options.n_startup or GPOptions().n_startup)
    return OptunaStrategy(context.windows, options, context.seed, context.label,
                          sampler=options.sampler)


register("random", _build_random, RandomOptions, "uniform random search in the box")
register("nelder-mead", _build_nelder_mead, NelderMeadOptions,
         "bounded Nelder-Mead from the starting gains")
register("gp", _build_gp, GPOptions, "Gaussian-process Bayesian optimisation")
register("optuna", _build_optuna, OptunaOptions, "Optuna's TPE or CMA-ES sampler")
