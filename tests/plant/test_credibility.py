"""The plant reproduces the paper's orders of magnitude for the physics' sake (Lee & Kim 2000).

Figures quoted: Table 1 (vendor gains), Table 2/3 (stage-1 window, y 0.022-0.078), Table 4
(final gains KP 200, KI 1, KL 500, KF 1300), Fig. 6 (errors grow with feedrate), Fig. 7 (KP and
KF the strong factors at stage 1).
"""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.control import sn_smaller
from taguchi_tune.plant import TABLE1_GAINS, AxisRequest, Gains, simulate

FEEDS = (1350.0, 4000.0, 6800.0)
# Taguchi's L9(3^4), as printed in the paper's Table 3.
L9 = [(1, 1, 1, 1), (1, 2, 2, 2), (1, 3, 3, 3), (2, 1, 2, 3), (2, 2, 3, 1), (2, 3, 1, 2),
      (3, 1, 3, 2), (3, 2, 1, 3), (3, 3, 2, 1)]
STAGE1 = {"KP": (40, 70, 100), "KI": (1, 3, 5), "KL": (500, 1000, 1500), "KF": (100, 200, 300)}


def _ys(gain_sets, motor="CSMG-04"):
    reqs = [AxisRequest(motor=motor, gains=g, feedrate=f, seed=i)
            for i, g in enumerate(gain_sets) for f in FEEDS]
    res = simulate(reqs)
    assert all(r.status == "ok" for r in res)
    return np.array([r.y for r in res]).reshape(len(gain_sets), 3), res


@pytest.mark.parametrize("motor", list(TABLE1_GAINS))
def test_table1_gains_stable_with_feedrate_dependent_errors(motor: str) -> None:
    ys, res = _ys([Gains(*TABLE1_GAINS[motor])], motor)
    # The column (CSMG-06) has the machine's heaviest friction (0.45 N·m, 24 % of rated) on the
    # drive's factory 40 Hz speed loop: at the vendor's KP 50 its 1350 value is 0.13, the
    # low-speed floor at its highest (docs/plant-model.md §3).
    assert np.all((ys > 0.01) & (ys < (0.15 if motor == "CSMG-06" else 0.1)))
    # Fig. 6: the errors vary greatly with feedrate (the lag grows with it) ...
    assert res[2].max_following_error > 3.0 * res[0].max_following_error
    # Fig. 6 is M5's; on the column the friction floor holds the 4000 value too (0.059 against
    # 0.067 at 6800), so only the maximum error's growth is asked of it.
    assert motor == "CSMG-06" or ys[0, 2] > 1.2 * ys[0, 1]
    # ... while the index at 1350 sits on the low-speed floor (Table 3's f_L column: 0.037-0.057
    # in every run): it is no longer the feedrate-proportional third of the 6800 value.
    assert ys[0, 0] > 0.4 * ys[0, 2]


def test_final_gains_clearly_better_than_table1() -> None:
    ys, _ = _ys([Gains(80, 4, 800, 100), Gains(200, 1, 500, 1300)])
    initial, final = ys
    assert np.all((final > 0.002) & (final < 0.03))  # 1350: the low-speed floor, ~0.02
    # -69 % and +7.6 dB: the 1350 column stays on the low-speed floor (docs/plant-model.md §5);
    # the paper's M5 gained 14.2 dB over Design of Experiment I, 7.9 dB on the machine (Fig. 14).
    assert final.mean() < 0.4 * initial.mean()
    assert sn_smaller(final) - sn_smaller(initial) > 6.0


def test_tuning_has_an_interior_optimum() -> None:
    ys, _ = _ys([Gains(200, 1, 500, 1300), Gains(280, 1, 500, 1300), Gains(200, 1, 500, 2500)])
    sn = [sn_smaller(row) for row in ys]
    assert sn[1] < sn[0] - 3.0  # high KP: the drive train's resonance bites
    # KF far above full feed-forward (~1536) overshoots; less than it did before the
    # low-speed floor (docs/plant-model.md §5), which no KF removes, held the 1350 value.
    assert sn[2] < sn[0] - 1.0


def test_stage1_window_orders_and_strong_factors() -> None:
    names = list(STAGE1)
    gain_sets = [Gains(*(STAGE1[n][lv - 1] for n, lv in zip(names, row, strict=True)))
                 for row in L9]
    ys, _ = _ys(gain_sets)
    assert ys.min() > 0.005 and ys.max() < 0.1
    sn = np.array([sn_smaller(row) for row in ys])
    delta = {}
    for col, name in enumerate(names):
        means = [sn[[i for i, row in enumerate(L9) if row[col] == lv]].mean() for lv in (1, 2, 3)]
        delta[name] = max(means) - min(means)
        if name in ("KP", "KF"):
            assert means[0] < means[1] < means[2]  # the paper's Fig. 7: rising to level 3
    assert min(delta["KP"], delta["KF"]) > 2.0 * max(delta["KI"], delta["KL"])
