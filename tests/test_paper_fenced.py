"""The paper's numbers stay in paper/, the plant and the paper's campaign (docs/design.md §1).

Generic layers — tuning/, campaign/, study/ and doe/ — and every backend but the Eclipse
simulator's own adapter must not name the paper's noise levels (1350 / 4000 / 6800 pulse/50 ms,
0.6 / 1.2 / 2.4 m/min), its Table 1 gains or the Eclipse; control/ (gains, trajectories, the
index y) does not either, nor the paper's pulse/50 ms unit, whose conversions are the plant's
(``plant/units.py``). The numbers below are the published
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
#: The paper's feedrate unit as prose and names write it (``pulse/50 ms``, ``feedrate_pulse50``).
_PULSE50 = re.compile(r"pulses?\s*(?:/|per)\s*50\s*ms|pulse_?50", re.IGNORECASE)

#: Lines of modules owned elsewhere that still name the paper (to be moved out); each entry
#: is ``path: (line text, ...)``, and its test is an expected failure until they go.
KNOWN: dict[str, tuple[str, ...]] = {}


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


def control_offences(text: str) -> list[str]:
    """:func:`offences`, and every line that speaks the paper's pulse/50 ms."""
    return list(dict.fromkeys(offences(text) + [line.strip() for line in text.splitlines()
                                                if _PULSE50.search(line)]))


def control_modules() -> list[str]:
    """The generic control layer's modules, relative to the package."""
    return sorted(p.relative_to(PACKAGE).as_posix() for p in (PACKAGE / "control").rglob("*.py"))


def _param(path: str) -> object:
    if path in KNOWN:
        return pytest.param(path, marks=pytest.mark.xfail(
            strict=True, reason=f"{path} still names the paper: {'; '.join(KNOWN[path])}"))
    return path


@pytest.mark.parametrize("path", [_param(p) for p in modules()])
def test_generic_modules_do_not_name_the_paper(path):
    assert offences((PACKAGE / path).read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("path", control_modules())
def test_control_names_neither_the_paper_nor_its_units(path):
    assert control_offences((PACKAGE / path).read_text(encoding="utf-8")) == []


def test_control_imports_no_plant():
    # The plant's package loads the compiled kernel: the generic layer must not pull it in
    # (nor the paper's units with it).
    import subprocess
    import sys

    code = ("import sys, taguchi_tune.control; "
            "print(sorted(m for m in sys.modules if m.startswith(('taguchi_tune.plant', "
            "'taguchi_tune.paper'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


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
    for text in ("Cruise speed in pulse/50 ms", "def f(feedrate_pulse50):", "10 pulses per 50ms",
                 "t.peak_speed_pulse50"):
        assert control_offences(text) == [text], text
    assert control_offences("speed in counts per second; logged every period") == []


def test_the_adapter_and_paper_hold_the_numbers():
    """Where the numbers live: the paper's module, and the simulator declares them."""
    from taguchi_tune.backends.registry import lookup

    assert paper.FEEDRATE_PULSE_50MS == (1350.0, 4000.0, 6800.0)
    assert paper.FEEDRATE_M_PER_MIN == (0.6, 1.2, 2.4)
    assert tuple(paper.TABLE1_GAINS.values()) == TABLE1
    assert lookup("simulator").noise == {"axis": {"feedrate": (1350.0, 4000.0, 6800.0)},
                                         "machine": {"feedrate_m_per_min": (0.6, 1.2, 2.4)}}
    assert offences((PACKAGE / ECLIPSE_ADAPTER).read_text(encoding="utf-8")) != []
    # The paper's unit is the plant's: 1350 pulse/50 ms are 27000 counts/s (Section 4).
    from taguchi_tune.plant.units import pulse50_to_counts_per_s

    assert pulse50_to_counts_per_s(1350) == pytest.approx(27000)
    assert not (PACKAGE / "control" / "units.py").exists()


# ------------------------------------------------------------------ no paper default in config
def _campaign(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def _without_noise() -> str:
    """The packaged paper campaign without its two ``noise`` keys."""
    from paper_campaign import paper_campaign_text

    return paper_campaign_text(**{
        "noise = { feedrate = [1350, 4000, 6800] }  # pulse / 50 ms (Table 2)\n": "",
        "noise = { feedrate_m_per_min = [0.6, 1.2, 2.4] }  # spindle-nose feedrate\n": "",
    })


def test_the_simulator_declares_the_noise_a_file_leaves_out(tmp_path):
    from taguchi_tune.campaign.config import load_campaign

    config, _ = load_campaign(_campaign(tmp_path, _without_noise()))
    # The levels written out in the stored campaign are the paper's (Table 2; Section 5).
    assert config.to_document()["doe1"]["noise"] == {"feedrate": [1350.0, 4000.0, 6800.0]}
    assert config.to_document()["doe2"]["noise"] == {"feedrate_m_per_min": [0.6, 1.2, 2.4]}


def test_a_file_s_own_noise_wins_over_the_backend_s(tmp_path):
    from paper_campaign import paper_campaign_text

    from taguchi_tune.campaign.config import load_campaign

    text = paper_campaign_text(**{"feedrate = [1350, 4000, 6800]": "feedrate = [1000, 2000]"})
    config, _ = load_campaign(_campaign(tmp_path, text))
    assert config.doe1.noise == {"feedrate": [1000.0, 2000.0]}


def test_a_backend_without_defaults_needs_the_key_one_line_exit_2_nothing_written(tmp_path):
    import subprocess
    import sys

    from paper_campaign import SIMULATOR_BACKEND

    text = _without_noise().replace(SIMULATOR_BACKEND, 'kind = "analytic"')
    path = _campaign(tmp_path, text)
    store = tmp_path / "c.sqlite"
    proc = subprocess.run([sys.executable, "-m", "taguchi_tune", "run", str(path), "--store",
                           str(store), "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stdout == "" and len(proc.stderr.strip().splitlines()) == 1
    line = text.splitlines().index("[doe1]") + 1
    assert f"{path}, line {line}, key 'doe1.noise'" in proc.stderr
    assert "analytic" in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_a_disabled_design_needs_no_noise(tmp_path):
    from paper_campaign import SIMULATOR_BACKEND

    from taguchi_tune.campaign.config import campaign_from_dict, load_campaign

    text = _without_noise().replace(SIMULATOR_BACKEND, 'kind = "analytic"').replace(
        "[doe1]\n", "[doe1]\nnoise = { feedrate = [1000, 2000] }\n").replace(
        "enabled = true\nmode", "enabled = false\nmode")
    config, _ = load_campaign(_campaign(tmp_path, text))
    assert "noise" not in config.to_document()["doe2"]
    # ... and reads back from the store's form as it was written.
    again = campaign_from_dict(config.to_document(), check_numbers=False)
    assert again.to_document() == config.to_document()


# ---------------------------------------------------------------- DOE II mode, procedure as data
def test_mode_paper_reads_as_per_axis_with_the_keys_stores_were_written_with(tmp_path):
    from paper_campaign import analytic_paper_text

    from taguchi_tune.campaign.config import campaign_from_dict, load_campaign
    from taguchi_tune.campaign.procedure import doe2_studies

    old, _ = load_campaign(_campaign(tmp_path, analytic_paper_text(
        **{'mode = "both"': 'mode = "paper"'})))
    new, _ = load_campaign(_campaign(tmp_path, analytic_paper_text(
        **{'mode = "both"': 'mode = "per-axis"'})))
    assert old.doe2.mode == new.doe2.mode == "per-axis"
    # A store written before holds mode "paper" in its campaign: it reads as the same studies.
    stored = old.to_document()
    stored["doe2"]["mode"] = "paper"
    for config in (old, new, campaign_from_dict(stored, check_numbers=False)):
        studies = doe2_studies(config, {})
        assert [(s.spec.key, s.spec.name, s.mode_label) for s in studies] == [
            ("doe2/baseline", "DOE-II initial gains", "initial"),
            ("doe2/paper", "DOE-II paper", "paper")]


def test_the_procedure_runs_doe1_then_doe2_from_doe1_s_results(tmp_path):
    from types import SimpleNamespace

    from paper_campaign import analytic_paper_text

    from taguchi_tune.campaign.config import load_campaign
    from taguchi_tune.campaign.procedure import PROCEDURE, run_procedure

    config, _ = load_campaign(_campaign(tmp_path, analytic_paper_text()))
    ran = []
    found = {"M2": 111.0, "M5": 222.0, "M7": 333.0}

    def run(study):
        ran.append((study.spec.key, study.baseline_key))
        gains = {a: {**g, "KP": found.get(a, g["KP"])} for a, g in study.baseline.items()}
        return SimpleNamespace(result=SimpleNamespace(gains=gains), finest_steps={},
                               baseline=study.baseline)

    done = run_procedure(config, run)
    assert [p.name for p in PROCEDURE] == list(done) == ["doe1", "doe2"]
    assert ran == [("doe1/M2", "doe1/M2/initial"), ("doe1/M5", "doe1/M5/initial"),
                   ("doe1/M7", "doe1/M7/initial"), ("doe2/baseline", "doe2/initial"),
                   ("doe2/paper", "doe2/start"), ("doe2/joint", "doe2/start")]
    assert list(done["doe1"]) == ["I", "II", "III"]
    assert list(done["doe2"]) == ["initial", "paper", "joint"]
    # DOE II starts every axis at its group's DOE I result; its baseline at the initial gains.
    start = done["doe2"]["paper"].baseline
    assert {a: g["KP"] for a, g in start.items()} == {
        "M1": 111, "M2": 111, "M3": 111, "M4": 222, "M5": 222, "M6": 222, "M7": 333, "M8": 333}
    assert done["doe2"]["initial"].baseline["M5"]["KP"] == 80  # Table 1, CSMG-04


def test_a_disabled_phase_runs_nothing(tmp_path):
    from paper_campaign import analytic_paper_text

    from taguchi_tune.campaign.config import load_campaign
    from taguchi_tune.campaign.procedure import run_procedure

    config, _ = load_campaign(_campaign(tmp_path, analytic_paper_text(
        **{"enabled = true\nmode": "enabled = false\nmode"})))
    keys = []
    done = run_procedure(config, lambda s: keys.append(s.spec.key))
    assert done["doe2"] == {} and keys == ["doe1/M2", "doe1/M5", "doe1/M7"]
