"""Windows never leave their factor's bounds, and always hold the study's number of levels.

A Design of Experiment II window opens around the Design of Experiment I result at
``step_factor`` times its finest step (docs/campaigns.md, "Design of Experiment II"). A result at
a bound, with a step too wide for the bounds, once gave a two-level window beside three-level
ones (a bare ``ValueError`` when the array was chosen); a too-wide step in a moved window could
put a level outside the bounds. Both are checked here against the definition: ``n`` distinct
levels, in order, inside ``[lower, upper]``, containing the value where the bounds allow.
"""

from __future__ import annotations

import numpy as np
import pytest
from strategy_conformance import register_examples

from taguchi_tune.campaign.engine import CampaignEngine
from taguchi_tune.campaign.memory_store import InMemoryStore
from taguchi_tune.campaign.session import make_backend
from taguchi_tune.tuning.windows import Window, _centered, window_around


def _inside(levels, lower, upper, n):
    assert len(levels) == n
    assert all(b > a for a, b in zip(levels, levels[1:], strict=False))
    assert levels[0] >= lower and levels[-1] <= upper


def test_a_result_at_the_lower_bound_with_a_wide_step_keeps_three_levels():
    # FF1 in [0, 1.5] at 0 with a step of 1.0 (twice a finest step of 0.5): 0/1/2 does not fit.
    w = window_around(0.0, 1.0, integer=False, lower=0.0, upper=1.5, name="FF1", n=3,
                      resolution=0.01)
    _inside(w.levels, 0.0, 1.5, 3)
    assert w.levels[0] == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_random_windows_stay_inside_their_bounds(seed):
    rng = np.random.default_rng(seed)
    for _ in range(300):
        integer = bool(rng.integers(2))
        lower = float(rng.integers(0, 5))
        upper = lower + float(rng.integers(2, 40))
        n = int(rng.choice([2, 3, 5]))
        if integer and upper - lower < n - 1:
            continue
        resolution = None if integer else float(rng.choice([0.01, 0.5]))
        value = float(rng.uniform(lower, upper))
        if integer:
            value = float(round(value))
        elif resolution is not None:
            value = round(value / resolution) * resolution
        step = float(rng.uniform(0.1, 3.0) * (upper - lower))
        w = window_around(value, step, integer=integer, lower=lower, upper=upper, n=n,
                          resolution=resolution)
        _inside(w.levels, lower, upper, n)
        moved = _centered(Window("g", w.levels, integer, lower, upper, resolution), value, step)
        _inside(moved, lower, upper, n)


CAMPAIGN = """
name = "feed-forward at zero"
[backend]
kind = "bowl"
target = { Pgain = 42.0, FF1 = 0.0 }
[factors.Pgain]
integer = false
bounds = [1, 300]
resolution = 0.5
[factors.FF1]
integer = false
bounds = [0, 1.5]
resolution = 0.01
[axes.X]
initial = { Pgain = 40, FF1 = 0.0 }
windows = { Pgain = [20, 40, 60], FF1 = [0.0, 0.5, 1.0] }
[doe1]
noise = { feedrate = [1000, 2000] }
max_stages = 1
[doe2]
enabled = true
mode = "both"
stages = 2
noise = { feed = [500, 1500] }
"""


def test_design_of_experiment_ii_opens_at_a_bound(tmp_path):
    register_examples()  # the bowl backend of docs/extending.md
    from taguchi_tune.campaign.config import load_campaign

    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN)
    config, _ = load_campaign(path)
    store = InMemoryStore(config.name)
    CampaignEngine(config, store, make_backend(config, tmp_path / "c.sqlite")).run()
    staged = [s for s in store.stages() if "windows" in s.plan and s.name.startswith("DOE-II")]
    assert len(staged) == 4  # two stages in each layout
    for stage in staged:
        for name, levels in stage.plan["windows"].items():
            low, high = (0.0, 1.5) if name.endswith("FF1") else (1.0, 300.0)
            _inside(levels, low, high, 3)
