"""A bowl, an example backend in one file (docs/extending.md): importing it registers ``[backend]
kind = "bowl"``, a made-up rig whose y grows with the gains' distance from ``target``."""

from typing import Literal

from pydantic import BaseModel, ConfigDict

from taguchi_tune.backends import ExperimentOutcome, SingleRunBackend
from taguchi_tune.backends.registry import register
from taguchi_tune.errors import InputError


class BowlOptions(BaseModel):
    """``[backend] kind = "bowl"``: the best gains (a gain not named has no effect)."""
    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: Literal["bowl"] = "bowl"
    target: dict[str, float] = {}


class BowlBackend(SingleRunBackend):
    name = "bowl"
    deterministic = True  # the same request measures the same (a real rig leaves it False)

    def __init__(self, options, context):
        super().__init__(workers=1)
        self.target = options.target

    def check(self, requests):  # refuse, before anything runs, what this rig cannot do
        if any(r.safety for r in requests):
            raise InputError("the bowl enforces no safety limit", about=("safety",))

    def run_one(self, request):  # where a real backend drives its hardware and logs
        y, feed = {}, 1 + sum(request.noise.values()) / 1e4  # worse at higher feedrates
        for axis, gains in request.gains.items():
            d = sum(((gains.get(g, t) - t) / (1 + abs(t))) ** 2 for g, t in self.target.items())
            y[axis] = 0.01 * (1 + d) * feed
        return ExperimentOutcome(status="done", y_axes=y)


register("bowl", BowlOptions, BowlBackend, "an example: a made-up rig with a known best")
