"""The catalogue of Taguchi's standard orthogonal arrays (docs/design.md Section 2).

The paper (Lee & Kim 2000, Section 4, Table 3) runs its experiments on L9(3^4); the catalogue
holds the arrays that Taguchi (*System of Experimental Design*, 1987), Phadke (*Quality
Engineering Using Robust Design*, 1989, Appendix C) and Minitab print, in their column order,
with level codes ``1 .. k``. Every array is built by a documented construction (see
:mod:`taguchi_tune.doe._construct`) or read from a data file naming its source, and is checked
strength-2 orthogonal with :func:`is_orthogonal` before it is handed out: some widely copied
tables are corrupt, so none is trusted unchecked.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from taguchi_tune.doe import _construct as build
from taguchi_tune.errors import InputError, RuntimeFailure

if TYPE_CHECKING:  # pandas is imported when a table is asked for: it slows the CLI's start
    import pandas as pd

__all__ = ["OrthogonalArray", "catalogue", "get_array", "is_orthogonal", "level_summary"]


def level_summary(levels: Sequence[int]) -> str:
    """Taguchi's notation for the columns' levels, e.g. ``"2^1 3^7"`` (levels ascending)."""
    counts: dict[int, int] = {}
    for k in levels:
        counts[int(k)] = counts.get(int(k), 0) + 1
    return " ".join(f"{k}^{counts[k]}" for k in sorted(counts))


@dataclass(frozen=True, eq=False)
class OrthogonalArray:
    """One orthogonal array: runs x columns of level codes ``1 .. k``.

    Parameters
    ----------
    name
        Taguchi's designation, e.g. ``"L9(3^4)"``.
    matrix
        ``(runs, columns)`` integer level codes; stored as a read-only copy.
    levels
        The number of levels of each column.
    source
        Where the array comes from (construction or published table).
    """

    name: str
    matrix: np.ndarray
    levels: tuple[int, ...]
    source: str

    def __post_init__(self) -> None:
        matrix = np.array(self.matrix, dtype=np.int64)  # a private copy
        if matrix.ndim != 2 or matrix.shape[1] != len(self.levels):
            raise ValueError(f"{self.name}: matrix shape {matrix.shape} does not match levels")
        if matrix.size and ((matrix < 1) | (matrix > np.array(self.levels))).any():
            raise ValueError(f"{self.name}: level codes outside 1..k")
        matrix.flags.writeable = False
        object.__setattr__(self, "matrix", matrix)
        object.__setattr__(self, "levels", tuple(int(k) for k in self.levels))

    @property
    def runs(self) -> int:
        """Number of runs (rows)."""
        return int(self.matrix.shape[0])

    @property
    def columns(self) -> int:
        """Number of columns."""
        return int(self.matrix.shape[1])

    def to_pandas(self) -> pd.DataFrame:
        """The array as a DataFrame: columns ``C1 .. Cn``, index ``run`` = 1 .. N."""
        import pandas as pd

        return pd.DataFrame(
            self.matrix,
            columns=[f"C{j + 1}" for j in range(self.columns)],
            index=pd.RangeIndex(1, self.runs + 1, name="run"),
        )


def is_orthogonal(
    matrix: np.ndarray | Sequence[Sequence[int]], levels: Sequence[int] | None = None
) -> bool:
    """Whether ``matrix`` is an orthogonal array of strength 2.

    Every column holds each of its levels equally often and every pair of columns holds each pair
    of levels equally often (``N / (k_i * k_j)`` times) - the defining property of an orthogonal
    array (Rao 1947; Hedayat, Sloane & Stufken 1999, Def. 1.1 for mixed levels, Sec. 9.1).

    Parameters
    ----------
    matrix
        ``(runs, columns)`` level codes ``1 .. k``.
    levels
        Levels per column; by default the largest code found in each column.

    Returns
    -------
    bool
        ``False`` also for codes outside ``1 .. k`` or counts that cannot divide evenly.
    """
    x = np.asarray(matrix)
    if x.ndim != 2 or x.shape[0] == 0 or not np.issubdtype(x.dtype, np.integer):
        return False
    runs, n_cols = x.shape
    if n_cols == 0:
        return True
    k = np.asarray(levels if levels is not None else x.max(axis=0), dtype=np.int64)
    if k.shape != (n_cols,) or (k < 1).any() or (x < 1).any() or (x > k).any():
        return False
    # One-hot coding: the Gram matrix's (i, j) block counts the level pairs of columns i and j.
    blocks = [(x[:, j][:, None] == np.arange(1, k[j] + 1)).astype(np.int64) for j in range(n_cols)]
    gram = np.hstack(blocks).T @ np.hstack(blocks)
    if (runs % k).any():
        return False
    # Expected counts: N/k_i on the diagonal blocks' diagonals (0 off it: one level per run),
    # N/(k_i k_j) everywhere in the off-diagonal blocks (-1, never matched, if not whole).
    expected = np.full_like(gram, -1)
    edges = np.concatenate([[0], np.cumsum(k)])
    for i in range(n_cols):
        for j in range(n_cols):
            block = (slice(edges[i], edges[i + 1]), slice(edges[j], edges[j + 1]))
            if i == j:
                expected[block] = np.diag(np.full(k[i], runs // k[i]))
            elif runs % (k[i] * k[j]) == 0:
                expected[block] = runs // (k[i] * k[j])
    return bool((gram == expected).all())


def _l36_base() -> np.ndarray:
    """OA(12, 2^3 3^1): the 2 x 2 x 3 factorial with the 2-level columns a, b, a+b and c."""
    ff = build.full_factorial((2, 2, 3))
    a, b, c = ff[:, 0] - 1, ff[:, 1] - 1, ff[:, 2]
    return np.column_stack([a + 1, b + 1, (a ^ b) + 1, c])


def _rao(q: int, m: int) -> Callable[[], np.ndarray]:
    return lambda: build.rao_hamming(q, m)


_RAO = "Rao-Hamming construction over GF({q}), Taguchi's standard column order"
_WANG_WU = (
    "Wang & Wu (1991) construction [B x 1_{s}, D + GF({s})] with B = {base} and the difference "
    "scheme {scheme}"
)

# (name, levels per column, builder, source), in the order of docs/design.md Section 2.
_SPECS: list[tuple[str, tuple[int, ...], Callable[[], np.ndarray], str]] = [
    ("L4(2^3)", (2,) * 3, _rao(2, 2), _RAO.format(q=2)),
    ("L8(2^7)", (2,) * 7, _rao(2, 3), _RAO.format(q=2)),
    ("L9(3^4)", (3,) * 4, _rao(3, 2), _RAO.format(q=3)),
    ("L12(2^11)", (2,) * 11, lambda: build.load_table("L12.csv"),
     "Taguchi (1987) / Phadke (1989, App. C) published table, data file doe/data/L12.csv"),
    ("L16(2^15)", (2,) * 15, _rao(2, 4), _RAO.format(q=2)),
    ("L16(4^5)", (4,) * 5, _rao(4, 2), _RAO.format(q=4)),
    ("L18(2^1 3^7)", (2,) + (3,) * 7,
     lambda: build.expand(build.full_factorial((2, 3)), "D6_3"),
     _WANG_WU.format(s=3, base="the 2 x 3 factorial", scheme="D(6,6;3) (doe/data/D6_3.csv)")
     + "; equals Taguchi's published L18 row for row"),
    ("L25(5^6)", (5,) * 6, _rao(5, 2), _RAO.format(q=5)),
    ("L27(3^13)", (3,) * 13, _rao(3, 3), _RAO.format(q=3)),
    ("L32(2^31)", (2,) * 31, _rao(2, 5), _RAO.format(q=2)),
    ("L32(2^1 4^9)", (2,) + (4,) * 9,
     lambda: build.expand(build.full_factorial((2, 4)), "D8_4"),
     _WANG_WU.format(s=4, base="the 2 x 4 factorial", scheme="D(8,8;4) from GF(8)")),
    ("L36(2^11 3^12)", (2,) * 11 + (3,) * 12,
     lambda: build.expand(build.load_table("L12.csv"), "D12_3"),
     _WANG_WU.format(s=3, base="L12(2^11)", scheme="D(12,12;3) (doe/data/D12_3.csv)")
     + "; equals Taguchi's published L36(2^11 3^12) row for row"),
    ("L36(2^3 3^13)", (2,) * 3 + (3,) * 13, lambda: build.expand(_l36_base(), "D12_3"),
     _WANG_WU.format(s=3, base="OA(12, 2^3 3^1)", scheme="D(12,12;3) (doe/data/D12_3.csv)")
     + "; Taguchi's layout (columns 5-16 are those of L36(2^11 3^12))"),
    ("L50(2^1 5^11)", (2,) + (5,) * 11,
     lambda: build.expand(build.full_factorial((2, 5)), "D10_5"),
     _WANG_WU.format(s=5, base="the 2 x 5 factorial", scheme="D(10,10;5) (doe/data/D10_5.csv)")),
    ("L54(2^1 3^25)", (2,) + (3,) * 25,
     lambda: build.expand(build.expand(build.full_factorial((2, 3)), "D6_3"), "D18_3"),
     _WANG_WU.format(s=3, base="L18(2^1 3^7)", scheme="D(18,18;3) = D(6,6;3) (+) D(3,3;3)")),
    ("L64(2^63)", (2,) * 63, _rao(2, 6), _RAO.format(q=2)),
    ("L64(4^21)", (4,) * 21, _rao(4, 3), _RAO.format(q=4)),
    ("L81(3^40)", (3,) * 40, _rao(3, 4), _RAO.format(q=3)),
]


@cache
def _catalogue() -> tuple[OrthogonalArray, ...]:
    arrays = []
    for name, levels, builder, source in _SPECS:
        array = OrthogonalArray(name=name, matrix=builder(), levels=levels, source=source)
        if not is_orthogonal(array.matrix, array.levels):
            raise RuntimeFailure(f"orthogonal array {name} failed its strength-2 check")
        arrays.append(array)
    return tuple(arrays)


def catalogue() -> list[OrthogonalArray]:
    """All standard arrays, smallest first (the order of docs/design.md Section 2).

    Returns
    -------
    list of OrthogonalArray
        A new list; the arrays themselves are shared and read-only.
    """
    return list(_catalogue())


_NAME = re.compile(r"^L\s*(\d+)\s*(?:\((.*)\))?$")
_TERM = re.compile(r"(\d+)\s*\^\s*(\d+)")


def _key(name: str) -> tuple[int, tuple[tuple[int, int], ...]] | None:
    """``(runs, ((level, count), ...))`` of a designation; ``()`` when no levels are given."""
    match = _NAME.match(name.strip().upper())
    if match is None:
        return None
    runs, inner = int(match.group(1)), match.group(2)
    if inner is None:
        return runs, ()
    terms = _TERM.findall(inner)
    if not terms or _TERM.sub("", inner).strip(" ,x*×") != "":
        return None
    return runs, tuple(sorted((int(k), int(n)) for k, n in terms))


def get_array(name: str) -> OrthogonalArray:
    """Look an array up by designation.

    Parameters
    ----------
    name
        ``"L9"``, ``"L9(3^4)"``, ``"l18"``, ``"L16(4^5)"``, ``"L18 (2^1 3^7)"``...; case and
        spaces do not matter. A bare ``"L16"``, ``"L32"``, ``"L36"`` or ``"L64"`` means the
        first-listed array of that size: L16(2^15), L32(2^31), L36(2^11 3^12), L64(2^63).

    Raises
    ------
    InputError
        For a name not in the catalogue; the message lists the names.
    """
    key = _key(name)
    if key is not None:
        for array in _catalogue():
            own = _key(array.name)
            assert own is not None
            if own[0] == key[0] and (not key[1] or own[1] == key[1]):
                return array
    names = ", ".join(a.name for a in _catalogue())
    raise InputError(f"unknown orthogonal array '{name}'; the catalogue has {names}")
