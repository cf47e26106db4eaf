"""The analysis facade: independent least-squares check of the ANOVA, invariants, pooling,
the confidence interval, interpolation, and the result's JSON and pandas forms."""

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taguchi_tune.cli._output import to_jsonable
from taguchi_tune.doe.analysis import analyze
from taguchi_tune.doe.anova import AUTO_POOLING_RULE, anova, f_sf
from taguchi_tune.doe.optimum import interpolate_peak
from taguchi_tune.errors import InputError

L9 = np.array([[1, 1, 1, 1], [1, 2, 2, 2], [1, 3, 3, 3], [2, 1, 2, 3], [2, 2, 3, 1],
               [2, 3, 1, 2], [3, 1, 3, 2], [3, 2, 1, 3], [3, 3, 2, 1]])
# L27 main-effect columns 1, 2, 5 = the 3^3 full factorial (here built directly).
FULL27 = np.array(list(itertools.product((1, 2, 3), repeat=3)))

TABLE3 = {
    "KP": L9[:, 0], "KI": L9[:, 1], "KL": L9[:, 2], "KF": L9[:, 3],
    "yL": [0.052, 0.049, 0.043, 0.038, 0.057, 0.041, 0.041, 0.037, 0.049],
    "yM": [0.063, 0.057, 0.052, 0.030, 0.036, 0.033, 0.024, 0.022, 0.026],
    "yH": [0.078, 0.070, 0.065, 0.038, 0.046, 0.041, 0.029, 0.026, 0.033],
}
GAINS = ["KP", "KI", "KL", "KF"]
Y3 = ["yL", "yM", "yH"]


def _rss(design: np.ndarray, y: np.ndarray) -> float:
    beta, *_ = np.linalg.lstsq(design, y, rcond=None)
    r = y - design @ beta
    return float(r @ r)


def _dummies(codes: np.ndarray) -> np.ndarray:
    # Treatment coding: one indicator column per level above the first.
    return np.column_stack([(codes == j).astype(float) for j in range(2, int(codes.max()) + 1)])


def _lstsq_ss(array: np.ndarray, y: np.ndarray) -> tuple[list[float], float]:
    """Factor SS as the RSS reduction when the factor is dropped from the full model."""
    n = array.shape[0]
    ones = np.ones((n, 1))
    blocks = [_dummies(array[:, j]) for j in range(array.shape[1])]
    full = np.hstack([ones, *blocks])
    rss_full = _rss(full, y)
    ss = []
    for j in range(len(blocks)):
        reduced = np.hstack([ones, *(b for i, b in enumerate(blocks) if i != j)])
        ss.append(_rss(reduced, y) - rss_full)
    return ss, rss_full


finite = st.floats(min_value=-100, max_value=100, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(st.lists(finite, min_size=9, max_size=9))
def test_sn_anova_matches_least_squares_on_l9(values):
    y = np.array(values)
    codes = {f"F{j}": L9[:, j] for j in range(3)}
    table = anova(codes, y)
    ss_ls, rss = _lstsq_ss(L9[:, :3], y)
    for j in range(3):
        assert table.rows[f"F{j}"].ss == pytest.approx(ss_ls[j], abs=1e-7 * (1 + rss))
    assert table.error.ss == pytest.approx(rss, abs=1e-7 * (1 + rss))
    # The error of an L9 with three factors is the unassigned column 4.
    col4 = anova({"c4": L9[:, 3]}, y).rows["c4"].ss
    assert table.error.ss == pytest.approx(col4, abs=1e-7 * (1 + col4))
    total = sum(r.ss for r in table.rows.values()) + table.error.ss
    assert total == pytest.approx(table.total.ss, abs=1e-7 * (1 + table.total.ss))


@settings(max_examples=30, deadline=None)
@given(st.lists(finite, min_size=54, max_size=54))
def test_raw_anova_matches_least_squares_with_replicates(values):
    y = np.array(values).reshape(27, 2)
    codes = {f"F{j}": FULL27[:, j] for j in range(3)}
    table = anova(codes, y, on="raw")
    stacked = np.repeat(FULL27, 2, axis=0)
    ss_ls, rss = _lstsq_ss(stacked, y.reshape(-1))
    for j in range(3):
        assert table.rows[f"F{j}"].ss == pytest.approx(ss_ls[j], abs=1e-7 * (1 + rss))
    assert table.error.df == 54 - 1 - 6
    assert table.error.ss == pytest.approx(rss, abs=1e-7 * (1 + rss))
    total = sum(r.ss for r in table.rows.values()) + table.error.ss
    assert total == pytest.approx(table.total.ss, abs=1e-7 * (1 + table.total.ss))


def test_pure_percent_sums_to_100_and_pooling_moves_ss_and_df():
    res = analyze(TABLE3, GAINS, Y3, pool=["KI", "KL"])
    a = res.anova
    assert a.error.df == 4
    assert a.error.ss == pytest.approx(a.rows["KI"].ss + a.rows["KL"].ss)
    assert a.rows["KI"].pooled and a.rows["KI"].f is None
    pure = sum(r.pure_percent for r in a.rows.values() if not r.pooled) + a.error.pure_percent
    assert pure == pytest.approx(100.0)
    assert res.optimum.in_model == ("KP", "KF")
    # Prediction over KP and KF only: grand + (KP3 - grand) + (KF3 - grand).
    t = res.response_table["sn"]
    g = t.grand_mean
    assert res.optimum.predicted_sn == pytest.approx(
        g + (t.levels["KP"][2] - g) + (t.levels["KF"][2] - g))


def test_auto_pooling_on_table3_pools_the_weak_gains():
    res = analyze(TABLE3, GAINS, Y3, pool="auto")
    assert set(res.anova.pooled) == {"KI", "KL"}  # the paper's "weak effects" (Fig. 7)
    assert res.pooling_rule == AUTO_POOLING_RULE
    assert res.anova.rows["KP"].p < 0.01
    assert res.optimum.ci95 is not None


def test_saturated_design_has_no_f_p_or_ci_and_says_so():
    res = analyze(TABLE3, GAINS, Y3)
    assert res.anova.error.df == 0
    assert all(r.f is None and r.p is None for r in res.anova.rows.values())
    assert res.optimum.ci95 is None
    assert any("saturated" in n for n in res.notes)


def test_confidence_interval_against_printed_f_table():
    # Soybean L9 (Yang & El-Haik 2003, Ex. 13.12) with B pooled: Ve = (2.667 + 0.667) / 4,
    # n_eff = 9 / (1 + 2 + 2); F(0.05; 1, 4) = 7.71 from a printed F table.
    soy = {"A": L9[:, 0], "B": L9[:, 1], "C": L9[:, 3], "y": [8, 12, 9, 11, 12, 15, 21, 18, 20]}
    res = analyze(soy, ["A", "B", "C"], ["y"], sn="none", pool=["B"])
    half = np.sqrt(7.71 * (10.0 / 3.0 / 4.0) / (9 / 5))
    lo, hi = res.optimum.ci95
    assert res.optimum.ci95_of == "mean"
    assert (hi - lo) / 2 == pytest.approx(half, rel=2e-3)
    assert (hi + lo) / 2 == pytest.approx(res.optimum.predicted_mean)


def test_f_sf_is_scipy_stats_f_sf_bit_for_bit():
    """The p-value without scipy.stats equals scipy.stats.f.sf, edge cases included."""
    from scipy import stats

    xs = [0.0, -1.0, 1e-300, 1e-8, 0.3, 1.0, 2.5, 7.7, 123.4, 1e6, 1e300, np.inf, np.nan]
    xs += list(np.random.default_rng(1).exponential(3.0, 40))
    for x, dfn, dfd in itertools.product(xs, (0, 0.5, 1, 2, 3, 8), (-1, 0, 1, 2, 4, 18, 26)):
        want = float(stats.f.sf(x, dfn, dfd))
        got = f_sf(float(x), dfn, dfd)
        assert got == want or (np.isnan(got) and np.isnan(want)), (x, dfn, dfd)
    # closed form at dfn = 2: (1 + x dfn / dfd) ** (-dfd / 2)
    assert f_sf(4.0, 2, 6) == pytest.approx(0.0787172, abs=1e-7)


def test_interpolation_cases():
    # -(x - 60)^2 on 40/70/100: a maximum inside the range at 60.
    x = [40.0, 70.0, 100.0]
    peak = interpolate_peak(x, [-(v - 60) ** 2 for v in x], "max")
    assert peak.status == "peak" and peak.value == pytest.approx(60.0)
    # Vertex at 130: beyond the range, clamped to the edge 100.
    beyond = interpolate_peak(x, [-(v - 130) ** 2 for v in x], "max")
    assert beyond.status == "beyond_range" and beyond.value == 100.0
    assert beyond.vertex == pytest.approx(130.0)
    # Opens upward while maximising: no peak, the better edge.
    up = interpolate_peak(x, [(v - 60) ** 2 for v in x], "max")
    assert up.status == "no_peak" and up.value == 100.0
    # The same parabola minimised has its minimum at 60; unequal spacing is fine.
    down = interpolate_peak([1.0, 3.0, 9.0], [(v - 4) ** 2 for v in (1.0, 3.0, 9.0)], "min")
    assert down.status == "peak" and down.value == pytest.approx(4.0)


def test_table3_with_physical_values_interpolates_kp_beyond_the_window():
    res = analyze(TABLE3, GAINS, Y3, level_values={"KP": [40, 70, 100], "KI": [1, 3, 5],
                                                   "KL": [500, 1000, 1500],
                                                   "KF": [100, 200, 300]})
    # The paper (Sec. 4): "values for KP and KF that maximise the S/N may be higher".
    assert res.optimum.interpolated["KP"].status == "beyond_range"
    assert res.optimum.interpolated["KP"].vertex > 100
    assert res.optimum.interpolated["KF"].status == "beyond_range"


def test_raw_anova_on_table3_uses_every_observation():
    res = analyze(TABLE3, GAINS, Y3, anova_on="raw")
    assert res.anova.on == "raw"
    assert res.anova.total.df == 26 and res.anova.error.df == 18
    assert res.optimum.ci95_of == "mean" and res.optimum.ci95 is not None
    # Smaller-the-better: the levels minimise the mean.
    t = res.response_table["mean"]
    for f, lvl in res.optimum.levels.items():
        assert t.levels[f][lvl - 1] == min(t.levels[f])


def test_to_dict_is_the_design_contract_and_valid_json():
    doc = analyze(TABLE3, GAINS, Y3, pool="auto").to_dict()
    for key in ("sn_type", "runs", "response_table", "delta", "rank", "anova", "optimum",
                "notes", "pooling_rule"):
        assert key in doc
    assert doc["runs"][0].keys() >= {"run", "levels", "mean", "sn"}
    assert set(doc["response_table"]) == {"sn", "mean"}
    assert len(doc["response_table"]["sn"]["KP"]) == 3
    rows = doc["anova"]["rows"]
    assert set(rows) == {"KP", "KI", "KL", "KF", "error", "total"}
    assert rows["KP"].keys() >= {"df", "ss", "ms", "f", "p", "percent", "pure_percent",
                                 "pooled"}
    assert doc["optimum"].keys() >= {"levels", "predicted_sn", "predicted_mean", "ci95",
                                     "in_runs", "best_run", "interpolated"}
    json.dumps(to_jsonable(doc), allow_nan=False)


def test_to_pandas_response_tables():
    frames = analyze(TABLE3, GAINS, Y3).to_pandas()
    sn = frames["sn"]
    assert list(sn.columns) == GAINS
    assert list(sn.index) == [1, 2, 3, "Delta", "Rank"]
    assert sn.loc["Rank", "KP"] == 1
    assert len(frames["runs"]) == 9


def test_text_report_has_minitab_tables():
    text = analyze(TABLE3, GAINS, Y3).to_text()
    assert "Response Table for Signal to Noise Ratios" in text
    assert "Response Table for Means" in text
    assert "Delta" in text and "Rank" in text and "Analysis of Variance" in text


def test_non_orthogonal_design_is_noted():
    t = {"A": [1, 1, 2, 2, 1], "B": [1, 2, 1, 2, 1], "y": [1.0, 2.0, 3.0, 4.0, 1.5]}
    res = analyze(t, ["A", "B"], ["y"], sn="none")
    assert any("not orthogonal" in n for n in res.notes)


@pytest.mark.parametrize(
    ("kwargs", "text"),
    [
        ({"factors": ["KX"]}, "no column 'KX'"),
        ({"pool": ["KX"]}, "unknown factor"),
        ({"pool": GAINS}, "every factor"),
        ({"sn": "biggest"}, "unknown S/N kind"),
        ({"anova_on": "both"}, "anova_on"),
    ],
)
def test_bad_arguments_are_input_errors(kwargs, text):
    args = {"factors": GAINS, "responses": Y3, **kwargs}
    with pytest.raises(InputError, match=text):
        analyze(TABLE3, **args)


def test_bad_level_codes_and_data():
    bad = dict(TABLE3, KP=[0, 1, 1, 2, 2, 2, 3, 3, 3])
    with pytest.raises(InputError, match="out of range"):
        analyze(bad, GAINS, Y3)
    zero = dict(TABLE3, yL=[0.0] * 9, yM=[0.0] * 9, yH=[0.0] * 9)
    with pytest.raises(InputError, match="run 1: all observations are 0"):
        analyze(zero, GAINS, Y3)
    with pytest.raises(InputError, match="at least 2 replicates"):
        analyze(TABLE3, GAINS, ["yL"], sn="nominal")


def test_dataframe_input_and_orthogonality_check():
    import pandas as pd

    from taguchi_tune.doe.anova import is_orthogonal

    df = pd.DataFrame({"run": range(11, 20), **TABLE3})
    res = analyze(df, GAINS, Y3)
    assert res.optimum.best_run == 18  # run labels come from the run column
    assert is_orthogonal({f: L9[:, j] for j, f in enumerate(GAINS)})
    assert not is_orthogonal({"A": [1, 1, 2, 2], "B": [1, 1, 2, 1]})


def test_nominal_the_best_picks_levels_by_sn_also_on_raw():
    res_sn = analyze(TABLE3, GAINS, Y3, sn="nominal")
    res_raw = analyze(TABLE3, GAINS, Y3, sn="nominal", anova_on="raw")
    t = res_sn.response_table["sn"]
    expected = {f: int(np.argmax(t.levels[f])) + 1 for f in GAINS}
    assert res_sn.optimum.levels == expected == res_raw.optimum.levels
