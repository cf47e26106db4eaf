"""The paper's numbers stay in paper/, the plant and the paper's campaign (docs/design.md §1).

Generic layers — tuning/, campaign/, study/ and doe/ — and every backend but the Eclipse
simulator's own adapter must not name the paper's noise levels (1350 / 4000 / 6800 pulse/50 ms,
0.6 / 1.2 / 2.4 m/min), its Table 1 gains or the Eclipse. The numbers below are the published
ones (Lee & Kim 2000, Table 1, Table 2 and Section 5), typed from the paper, not read from
:mod:`taguchi_tune.paper`; the scan reads each module's text, docstrings and comments included
(citing "Section 4" is fine: a section number is not a level).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import taguchi_tune
from taguchi_tune import paper

PACKAGE = Path(taguchi_tune.__file__).parent
GENERIC = ("tuning", "campaign", "study", "doe")
#: The one backend allowed to know the machine it simulates.
ECLIPSE_ADAPTER = "backends/simulator.py"

#: Table 1: KP, KI, KL, KF of the three motor classes.
TABLE1 = ((50, 3, 1000, 100), (80, 4, 800, 100), (60, 2, 1000, 3))
#: Sequences of levels: Design of Experiment I's feedrates and II's, then Table 1's rows.
SEQUENCES = ((1350, 4000, 6800), (0.6, 1.2, 2.4), *TABLE1)

_NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?:[eE][+-]?\d+)?(?![\w.])")
_ECLIPSE = re.compile(r"\beclipse\b", re.IGNORECASE)
#: A paper-only level inside a name as well (a column ``y_f1350``), not inside a longer number.
_SINGLE = re.compile(r"(?<![\d.])(?:1350|6800)(?:\.0*)?(?![\d.])")

#: Lines of modules owned elsewhere that still name the paper (to be moved out); each entry
#: is ``path: (line text, ...)``, and its test is an expected failure until they go.
KNOWN: dict[str, tuple[str, ...]] = {
    "study/studyfile.py": (
        "checks the model cannot make alone (plants of the Eclipse, registered strategies, "
        "methods",
        'raise InputError(f"plant {p!r} is not an axis of the Eclipse "',
    ),
}


def offences(text: str) -> list[str]:
    """Every line of ``text`` that names a paper number, a Table 1 row or the Eclipse."""
    out = []
    lines = text.splitlines()
    numbers: list[tuple[float, int]] = []  # (value, line index) of every number, in order
    for i, line in enumerate(lines):
        if _ECLIPSE.search(line) or _SINGLE.search(line):
            out.append(line.strip())
        numbers += [(float(m.group()), i) for m in _NUMBER.finditer(line)]
    values = [v for v, _ in numbers]
    for j, (_, i) in enumerate(numbers):
        for seq in SEQUENCES:
            if tuple(values[j:j + len(seq)]) == tuple(float(v) for v in seq):
                out.append(lines[i].strip())
    return list(dict.fromkeys(out))


def modules() -> list[str]:
    """The modules the fence applies to, relative to the package."""
    paths = [p for folder in GENERIC for p in (PACKAGE / folder).rglob("*.py")]
    paths += [p for p in (PACKAGE / "backends").rglob("*.py")
              if p.relative_to(PACKAGE).as_posix() != ECLIPSE_ADAPTER]
    return sorted(p.relative_to(PACKAGE).as_posix() for p in paths)


def _param(path: str) -> object:
    if path in KNOWN:
        return pytest.param(path, marks=pytest.mark.xfail(
            strict=True, reason=f"{path} still names the paper: {'; '.join(KNOWN[path])}"))
    return path


@pytest.mark.parametrize("path", [_param(p) for p in modules()])
def test_generic_modules_do_not_name_the_paper(path):
    assert offences((PACKAGE / path).read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("path", sorted(KNOWN))
def test_the_known_offences_are_exactly_those_listed(path):
    """The list above stays true: a fixed line or a new one shows here."""
    assert offences((PACKAGE / path).read_text(encoding="utf-8")) == list(KNOWN[path])


def test_the_scan_finds_each_kind_of_offence():
    # The scanner itself: each pattern is caught in the forms code writes it, others are not.
    assert offences("noise = {'feedrate': [1350.0, 4000.0, 6800.0]}") != []
    assert offences("feedrate_m_per_min = [0.6, 1.2,\n 2.4]") != []
    assert offences('initial = { KP = 80, KI = 4, KL = 800, KF = 100 }') != []
    assert offences('"""On the simulated Eclipse."""') != []
    assert offences("columns y_f1350 and y_f6800") != []
    assert offences("bounds = [0, 4000]  # Section 4, Table 2; window 0.6 .. 1.2") == []
    assert offences("levels = (1, 2, 3); key = 'x/n3'; eclipse_paper = 1; n = 13500") == []


def test_the_adapter_and_paper_hold_the_numbers():
    """Where the numbers live: the paper's module, and the simulator declares them."""
    from taguchi_tune.backends.registry import lookup

    assert paper.FEEDRATE_PULSE_50MS == (1350.0, 4000.0, 6800.0)
    assert paper.FEEDRATE_M_PER_MIN == (0.6, 1.2, 2.4)
    assert tuple(paper.TABLE1_GAINS.values()) == TABLE1
    assert lookup("simulator").noise == {"axis": {"feedrate": (1350.0, 4000.0, 6800.0)},
                                         "machine": {"feedrate_m_per_min": (0.6, 1.2, 2.4)}}
    assert offences((PACKAGE / ECLIPSE_ADAPTER).read_text(encoding="utf-8")) != []
