"""The interaction option: an array that keeps a pair's interaction clear, and the pair's best
cell confirmed beside the additive optimum (docs/campaigns.md, "Interactions").

Expected values are computed here from the array and the responses with plain numpy.
"""

from __future__ import annotations

import numpy as np
import pytest
from strategy_study import FIRST, measure, start, windows

from taguchi_tune.doe.interactions import interaction_columns
from taguchi_tune.errors import InputError
from taguchi_tune.tuning.taguchi import TaguchiStrategy

# S/N (dB) of each (Pgain, FF1) cell of the first windows: the row means prefer Pgain level 3
# (28.7 dB against 26.7 and 20), the column means FF1 level 3 (26.7 against 24.3), so the
# additive optimum is the poor (3, 3) cell; the best cell is (1, 3).
CELLS = ((20.0, 20.0, 40.0), (20.0, 20.0, 20.0), (33.0, 33.0, 20.0))


def saddle(g, feed):
    """Pgain and FF1 interact; Igain and FF2 do not matter."""
    p = min(max(round((g["Pgain"] - 20) / 20), 0), 2)
    f = min(max(round(g["FF1"] * 2), 0), 2)
    return 10 ** (-CELLS[p][f] / 20) * (1 + feed / 40000)


def test_the_array_keeps_the_pairs_interaction_columns_clear():
    s = TaguchiStrategy(windows(), interactions=[("Pgain", "FF1")], vertex="off")
    assert s.array.name.startswith("L27")
    cols = {g: c + 1 for (_, g), c in s.columns.items()}  # 1-based, as the tables are
    clear = set(interaction_columns("L27", cols["Pgain"], cols["FF1"]))
    assert len(clear) == 2 and not clear & set(cols.values())


def test_the_pairs_best_cell_is_confirmed_beside_the_additive_optimum():
    s = TaguchiStrategy(windows(), interactions=[("Pgain", "FF1")], vertex="off")
    h = start(saddle)
    stage = s.propose(h).next
    assert len(stage.candidates) == 27
    measured = measure(stage, saddle)
    h = h.then(measured)
    confirmation = s.propose(h).next
    labels = [c.label for c in confirmation.candidates]
    assert labels == ["additive", "interaction"]
    # Plain numpy: row S/N, main-effect levels, and the best (Pgain, FF1) cell.
    y = measured.y["X"]
    sn = -10 * np.log10(np.mean(y ** 2, axis=1))
    matrix = s.array.matrix
    cols = {g: c for (_, g), c in s.columns.items()}
    main = {g: int(np.argmax([sn[matrix[:, cols[g]] == lv].mean() for lv in (1, 2, 3)])) + 1
            for g in cols}
    cells = {(a, b): sn[(matrix[:, cols["Pgain"]] == a) & (matrix[:, cols["FF1"]] == b)].mean()
             for a in (1, 2, 3) for b in (1, 2, 3)}
    best = max(cells, key=cells.get)
    assert best != (main["Pgain"], main["FF1"])  # the saddle fools the main effects
    additive, paired = (c.gains["X"] for c in confirmation.candidates)
    levels = {g: FIRST[("X", g)] for g in cols}
    assert additive == {g: levels[g][main[g] - 1] for g in cols}
    assert paired["Pgain"] == levels["Pgain"][best[0] - 1]
    assert paired["FF1"] == levels["FF1"][best[1] - 1]
    assert {g: paired[g] for g in ("Igain", "FF2")} == {g: additive[g] for g in ("Igain", "FF2")}
    # The confirmation decides: the paired candidate measures better and is chosen.
    h = h.then(measure(confirmation, saddle))
    decision = s.propose(h).decisions[0].record
    assert decision.chosen == "interaction"
    assert decision.chosen_label == "interaction optimum (confirmed)"
    assert s.result(h).gains["X"]["Pgain"] == paired["Pgain"]


def test_without_an_interaction_in_the_data_only_the_additive_optimum_is_confirmed():
    s = TaguchiStrategy(windows(), interactions=[("Pgain", "FF1")], vertex="off")
    h = start()
    h = h.then(measure(s.propose(h).next))
    assert [c.label for c in s.propose(h).next.candidates] == [""]


@pytest.mark.parametrize(("pairs", "design", "message"), [
    ([("Pgain", "Nope")], "per-axis", "Nope is not a factor of the study"),
    ([("Pgain", "Pgain")], "per-axis", "a repeat or a factor with itself"),
    ([("Pgain", "FF1"), ("FF1", "Pgain")], "per-axis", "a repeat"),
    ([("Pgain", "FF1")], "joint", "applies to per-axis designs"),
])
def test_bad_pairs_are_refused_with_one_line(pairs, design, message):
    with pytest.raises(InputError, match=message):
        TaguchiStrategy(windows(), interactions=pairs, design=design)
