"""Constructions of the catalogue's orthogonal arrays (level codes ``1 .. k``).

Two constructions cover the whole catalogue of docs/design.md Section 2:

* **Rao-Hamming** (Rao 1947; Hedayat, Sloane & Stufken, *Orthogonal Arrays*, 1999, Sec. 3.4):
  the runs are the ``q^m`` points ``x`` of GF(q)^m, the columns the linear forms ``c . x`` for the
  nonzero ``c`` whose last nonzero coordinate is 1 (one per projective point). Ordering the forms
  by the integer ``sum_i c_i q^i`` (basic factor ``a`` = coordinate 0 = most significant digit of
  the run number) gives Taguchi's standard column order: for 2 levels, column ``j`` is the Yates
  combination of the bits of ``j`` (so the L8 interaction of columns 1 and 2 is column 3); for
  3 levels it gives L9 = a, b, a+b, 2a+b and L27 = a, b, a+b, 2a+b, c, a+c, 2a+c, b+c, ...,
  Taguchi's (1987) and Phadke's (1989, Appendix C) tables row for row.
* **Difference schemes** (Wang & Wu, JASA 86 (1991) 450-456; Hedayat et al. 1999, Ch. 6 and 9):
  from a difference scheme ``D(r, c; s)`` and an orthogonal array ``B`` with ``r`` runs, the
  ``r*s`` runs ``(i, w)``, ``w`` in GF(s), given by ``[B[i], D[i] + w]`` form an orthogonal array
  (``B``'s columns are repeated ``s`` times, and every ``D`` column plus ``w`` sweeps GF(s) within
  each ``B`` run). This builds L18, L32(2^1 4^9), both L36, L50 and L54.
"""

from __future__ import annotations

import itertools
from functools import cache
from importlib import resources

import numpy as np

from taguchi_tune.doe._galois import GaloisField, galois_field
from taguchi_tune.errors import RuntimeFailure

__all__ = [
    "rao_hamming_coefficients",
    "rao_hamming",
    "full_factorial",
    "load_table",
    "difference_scheme",
    "is_difference_scheme",
    "expand",
]


def rao_hamming_coefficients(q: int, m: int) -> np.ndarray:
    """Coefficient vectors of the Rao-Hamming columns in Taguchi's column order.

    Parameters
    ----------
    q
        The field order (levels per column).
    m
        The number of basic factors; the array has ``q^m`` runs.

    Returns
    -------
    numpy.ndarray
        ``((q^m - 1) / (q - 1), m)`` field elements; row ``j`` defines column ``j + 1``.
    """
    rows = []
    for number in range(1, q**m):
        digits = [(number // q**i) % q for i in range(m)]
        last = max(i for i in range(m) if digits[i])
        if digits[last] == 1:  # one representative per projective point
            rows.append(digits)
    return np.array(rows, dtype=np.int64)


def _points(q: int, m: int) -> np.ndarray:
    """All points of GF(q)^m in run order: coordinate 0 is the slowest (most significant)."""
    return np.array(list(itertools.product(range(q), repeat=m)), dtype=np.int64)


def rao_hamming(q: int, m: int) -> np.ndarray:
    """The Rao-Hamming array OA(q^m, q^((q^m-1)/(q-1)), 2), level codes ``1 .. q``."""
    field = galois_field(q)
    return field.combine(rao_hamming_coefficients(q, m), _points(q, m)) + 1


def full_factorial(levels: tuple[int, ...]) -> np.ndarray:
    """All level combinations, first factor slowest, level codes ``1 .. k``."""
    return np.array(list(itertools.product(*(range(1, k + 1) for k in levels))), dtype=np.int64)


def load_table(filename: str) -> np.ndarray:
    """Read an integer table from ``doe/data/filename`` (CSV, ``#`` comment lines).

    The file is part of the installed package and is only read.
    """
    text = resources.files("taguchi_tune").joinpath("doe", "data", filename).read_text("utf-8")
    rows = [
        [int(cell) for cell in line.split(",")]
        for line in text.splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]
    table = np.array(rows, dtype=np.int64)
    if table.ndim != 2:
        raise RuntimeFailure(f"data file {filename} is not a rectangular table")
    return table


def is_difference_scheme(scheme: np.ndarray, field: GaloisField) -> bool:
    """Whether every pair of columns differs by each field element equally often."""
    r, c = scheme.shape
    q = field.order
    if r % q or scheme.min() < 0 or scheme.max() >= q:
        return False
    negative = np.array([int(np.flatnonzero(field.add[a] == 0)[0]) for a in range(q)])
    for i, j in itertools.combinations(range(c), 2):
        difference = field.add[scheme[:, i], negative[scheme[:, j]]]
        if not (np.bincount(difference, minlength=q) == r // q).all():
            return False
    return True


def _gf8_scheme_over_gf4() -> np.ndarray:
    """D(8, 8; 4): the GF(8) multiplication table projected onto GF(4)'s additive group.

    ``x*y - x*y'`` runs over GF(8) once as ``x`` does; dropping the top bit is a homomorphism of
    (Z_2^3, XOR) onto (Z_2^2, XOR), GF(4)'s additive group, so each element appears twice.
    """
    return galois_field(8).mul & 0b11


def _kronecker_sum(first: np.ndarray, second: np.ndarray, field: GaloisField) -> np.ndarray:
    """D1 (+) D2: entry ((r1, r2), (c1, c2)) = D1[r1, c1] + D2[r2, c2], a difference scheme."""
    return field.add[
        first[:, None, :, None], second[None, :, None, :]
    ].reshape(first.shape[0] * second.shape[0], first.shape[1] * second.shape[1])


@cache
def difference_scheme(name: str) -> tuple[np.ndarray, int]:
    """A difference scheme by name: ``"D6_3"``, ``"D8_4"``, ``"D10_5"``, ``"D12_3"``, ``"D18_3"``.

    Returns
    -------
    tuple
        The scheme (field elements) and the field order; checked before it is returned.
    """
    if name == "D8_4":
        scheme, q = _gf8_scheme_over_gf4(), 4
    elif name == "D18_3":
        six, q = difference_scheme("D6_3")
        three = galois_field(3).mul  # the multiplication table of GF(3) is a D(3, 3; 3)
        scheme = _kronecker_sum(six, three, galois_field(3))
    else:
        scheme, q = load_table(f"{name}.csv"), int(name.rsplit("_", 1)[1])
    if not is_difference_scheme(scheme, galois_field(q)):
        raise RuntimeFailure(f"difference scheme {name} is corrupt")
    scheme.flags.writeable = False
    return scheme, q


def expand(base: np.ndarray, scheme_name: str) -> np.ndarray:
    """The array ``[B (x) 1_s, D (+) GF(s)]`` of Wang & Wu (1991), level codes ``1 .. k``.

    Parameters
    ----------
    base
        An orthogonal array ``B`` (codes ``1 .. k``) with as many runs as the scheme has rows;
        its run ``i`` is paired with the scheme's row ``i``.
    scheme_name
        The difference scheme ``D(r, c; s)`` (see :func:`difference_scheme`).

    Returns
    -------
    numpy.ndarray
        ``r*s`` runs (run ``(i, w)`` is row ``i*s + w``) by ``B``'s columns followed by ``c``
        columns of ``s`` levels.
    """
    scheme, q = difference_scheme(scheme_name)
    field = galois_field(q)
    if base.shape[0] != scheme.shape[0]:
        raise ValueError("the base array and the difference scheme differ in run count")
    shifts = np.arange(q)
    body = field.add[scheme[:, None, :], shifts[None, :, None]] + 1
    head = np.repeat(base, q, axis=0)
    return np.hstack([head, body.reshape(-1, scheme.shape[1])])
