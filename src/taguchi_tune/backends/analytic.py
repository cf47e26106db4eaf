"""A deterministic closed-form backend: a test double with a known optimum, for engine tests.

Not a plant model (the simulator backend is). Its quality characteristic is built so that the
smaller-the-better S/N ratio of the Taguchi method (Lee & Kim 2000, section 3,
η = −10·log10(Σ y²/n)) is *exactly additive* in the gains, which is the assumption of the
Taguchi additive model (Phadke, *Quality Engineering Using Robust Design*, 1989, ch. 3):

    y(g, f) = y0 · m(f) · exp( Σ_gain w_gain · ((g_gain − g*_gain) / s_gain)² )
    η(g)    = −10·log10(y0² · mean_f m(f)²) − (20 / ln 10) · Σ_gain w_gain · ((g − g*) / s)²

so each gain's effect on η is a parabola peaking at its optimum g*, independent of the others.
A staged tuning engine run on it must move every window towards g* and stop there; tests can
compute the expected S/N by hand from the formula. The noise multiplier is
``m(f) = 1 + noise_slope · (f / reference_feedrate − 1)``.

A gain set with ``KP <= trip_ratio · KI`` trips (a crude stand-in for the closed-loop
instability of an over-integrated position loop), so engines see tripped outcomes too.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

from taguchi_tune.backends.base import ExperimentBackend, ExperimentOutcome, ExperimentRequest
from taguchi_tune.backends.registry import BackendContext, register
from taguchi_tune.backends.traces import describe_traces

__all__ = ["AnalyticBackend", "AnalyticModel"]


def _default_optimum() -> dict[str, float]:
    # Inside the paper's stage-1 windows for M5 (Table 2), away from their centres.
    return {"KP": 90.0, "KI": 2.0, "KL": 700.0, "KF": 260.0}


def _default_scale() -> dict[str, float]:
    return {"KP": 40.0, "KI": 3.0, "KL": 800.0, "KF": 150.0}


def _default_weight() -> dict[str, float]:
    return {"KP": 1.0, "KI": 0.3, "KL": 0.1, "KF": 0.6}


@dataclass(frozen=True)
class AnalyticModel:
    """Parameters of the closed-form characteristic (see the module docstring).

    Parameters
    ----------
    optimum, scale, weight
        ``g*``, ``s`` and ``w`` per gain name; gains not listed have no effect.
    axis_optimum
        Per-axis overrides of ``optimum`` (identical motors want slightly different gains,
        the paper's Table 5).
    y0
        The characteristic at the optimum and the reference feedrate.
    reference_feedrate, noise_slope
        The noise multiplier ``m(f) = 1 + noise_slope · (f / reference_feedrate − 1)``;
        the noise factor is ``noise["feedrate"]`` (reference when absent).
    trip_ratio
        Experiments with ``KP <= trip_ratio · KI`` trip; 0 disables tripping.
    """

    optimum: Mapping[str, float] = field(default_factory=_default_optimum)
    scale: Mapping[str, float] = field(default_factory=_default_scale)
    weight: Mapping[str, float] = field(default_factory=_default_weight)
    axis_optimum: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    y0: float = 0.02
    reference_feedrate: float = 4000.0
    noise_slope: float = 0.3
    trip_ratio: float = 5.0

    def __post_init__(self) -> None:
        if self.y0 <= 0 or self.reference_feedrate <= 0:
            raise ValueError("y0 and reference_feedrate must be positive")
        for name in self.optimum:
            if self.scale.get(name, 0.0) <= 0:
                raise ValueError(f"scale of {name} must be positive")

    def penalty(self, axis: str, gains: Mapping[str, float]) -> float:
        """``Σ w·((g − g*)/s)²`` for one axis (the exponent of the characteristic).

        Parameters
        ----------
        axis
            The axis (selects its ``axis_optimum`` overrides).
        gains
            Gain name -> value; a gain not given sits at its optimum.
        """
        optimum = {**self.optimum, **self.axis_optimum.get(axis, {})}
        return math.fsum(
            self.weight.get(name, 0.0) * ((gains.get(name, best) - best) / self.scale[name]) ** 2
            for name, best in optimum.items()
        )

    def noise_multiplier(self, noise: Mapping[str, float]) -> float:
        """``m(f)`` for the request's ``noise`` levels."""
        feedrate = noise.get("feedrate", self.reference_feedrate)
        return 1.0 + self.noise_slope * (feedrate / self.reference_feedrate - 1.0)

    def y(self, axis: str, gains: Mapping[str, float], noise: Mapping[str, float]) -> float:
        """The characteristic of one axis.

        Parameters
        ----------
        axis, gains
            As for :meth:`penalty`.
        noise
            The noise levels (``feedrate`` is used).
        """
        return self.y0 * self.noise_multiplier(noise) * math.exp(self.penalty(axis, gains))

    def trips(self, gains: Mapping[str, float]) -> bool:
        """Whether this set of ``gains`` trips the axis."""
        return self.trip_ratio > 0 and gains.get("KP", 0.0) <= self.trip_ratio * gains.get(
            "KI", 0.0
        )


class AnalyticBackend(ExperimentBackend):
    """Runs requests through an :class:`AnalyticModel`, instantly and deterministically.

    Parameters
    ----------
    model
        The characteristic; the default has its optimum at KP 90, KI 2, KL 700, KF 260.
    """

    name = "analytic"
    #: Seeded: the same request gives the same outcome (experiment keys seed the noise).
    deterministic = True

    def __init__(self, model: AnalyticModel | None = None) -> None:
        self.model = model or AnalyticModel()
        self.runs = 0  # experiments run so far (engine tests check nothing ran twice)

    def run_one(self, request: ExperimentRequest) -> ExperimentOutcome:
        """Run one ``request``: y per axis, ``y`` their mean; tripped if any axis trips."""
        self.runs += 1
        tripped = [axis for axis in request.axes if self.model.trips(request.gains[axis])]
        if tripped:
            return ExperimentOutcome(
                status="tripped",
                message=f"{', '.join(tripped)}: KP <= {self.model.trip_ratio:g} * KI",
            )
        y_axes = {
            axis: self.model.y(axis, request.gains[axis], request.noise) for axis in request.axes
        }
        if len(y_axes) == 1:
            return ExperimentOutcome(status="done", y=next(iter(y_axes.values())))
        return ExperimentOutcome(status="done", y_axes=y_axes)

    def iter_results(
        self, requests: Sequence[ExperimentRequest]
    ) -> Iterator[tuple[int, ExperimentOutcome]]:
        """Yield the outcomes of ``requests`` in order."""
        for index, request in enumerate(requests):
            yield index, self.run_one(request)

    def responses(self, mode: str) -> tuple[str, ...] | None:
        """Only the index ``y``: no other metric."""
        return ()

    def describe(self) -> dict[str, Any]:
        """Name and the model's optimum (it logs no traces)."""
        return {"name": self.name, "plant": "closed-form test characteristic (analytic)",
                "optimum": dict(self.model.optimum), **describe_traces({})}


class AnalyticOptions(BaseModel):
    """``[backend] kind = "analytic"``: no options."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["analytic"] = "analytic"


def _build(options: AnalyticOptions, context: BackendContext) -> AnalyticBackend:
    return AnalyticBackend()


register("analytic", AnalyticOptions, _build, "a closed-form characteristic, for tests and demos")
