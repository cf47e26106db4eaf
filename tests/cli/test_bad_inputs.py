"""Bad inputs, command by command: exit code, one stderr line saying where, nothing written.

Each case builds its files in a fresh folder, runs the command in-process and checks: the exit
code (2 for the user's input, 1 for the system), exactly one line on stderr that starts with
``taguchi-tune COMMAND: error:`` and names the file / line / key / column, no traceback, and a
folder left byte for byte as it was (docs/errors.md).
"""

from __future__ import annotations

import errno
import re
import shutil
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from paper_campaign import analytic_paper_text, finished_analytic_store, paper_campaign_text

from taguchi_tune.cli import main

ROOT = Path(__file__).resolve().parents[2]
DESIGN = (ROOT / "examples" / "design_m5_stage1.toml").read_text()
TABLE3 = (ROOT / "examples" / "paper_table3.csv").read_text()
GOOD_CSV = "A,B,y1,y2\n1,1,1,2\n1,2,3,4\n2,1,5,6\n2,2,7,8\n"
STUDY = ('plants = ["M5"]\nbudgets = [33]\nrepetitions = 2\nheldout = 1\n\n'
         '[methods.taguchi]\nstrategy = "taguchi"\n')


@pytest.fixture(scope="module")
def built_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished campaign store (the paper's campaign on the analytic backend)."""
    return finished_analytic_store(tmp_path_factory.mktemp("store"))


def _csv(body: str) -> Callable[[Path], None]:
    return lambda d: (d / "t.csv").write_text(body)


def _design(old: str = "", new: str = "") -> Callable[[Path], None]:
    def make(d: Path) -> None:
        assert old in DESIGN
        (d / "d.toml").write_text(DESIGN.replace(old, new, 1) if old else DESIGN)
    return make


def _both(*makers: Callable[[Path], None]) -> Callable[[Path], None]:
    def make(d: Path) -> None:
        for m in makers:
            m(d)
    return make


def _file(name: str, content: bytes | str = "") -> Callable[[Path], None]:
    def make(d: Path) -> None:
        data = content.encode() if isinstance(content, str) else content
        (d / name).write_bytes(data)
    return make


def _study(old: str = "", new: str = "") -> Callable[[Path], None]:
    def make(d: Path) -> None:
        assert old in STUDY
        (d / "s.toml").write_text(STUDY.replace(old, new, 1) if old else STUDY)
    return make


def _campaign(*pairs: str, text: Callable[..., str] = paper_campaign_text
              ) -> Callable[[Path], None]:
    """``c.toml``: the packaged campaign with ``old, new, old, new ...`` replaced."""
    def make(d: Path) -> None:
        (d / "c.toml").write_text(text(**dict(zip(pairs[::2], pairs[1::2], strict=True))))
    return make


#: The external backend of the pid rig example (its program need not exist for these cases).
EXTERNAL = ('kind = "simulator"\nmachine = "eclipse"\nunit_variation = true          '
            '# identical motors differ unit to unit (Table 5)')


def _external(env: str) -> Callable[[Path], None]:
    return _campaign(EXTERNAL, f'kind = "external"\ncommand = "true"\nenv = {env}',
                     "enabled = true", "enabled = false")


def _twin_text(**replace: str) -> str:
    """The packaged campaign with Design of Experiment I tuned by the twin strategy (the Taguchi
    strategy's keys and tables left out: the twin refuses them)."""
    text = paper_campaign_text(**replace)
    head, rest = text.split('strategy = "taguchi"\n', 1)
    return head + 'strategy = "twin"\n\n' + rest[rest.index("[doe2]"):]


def _dir(name: str) -> Callable[[Path], None]:
    return lambda d: (d / name).mkdir()


def _sqlite(name: str) -> Callable[[Path], None]:
    def make(d: Path) -> None:
        conn = sqlite3.connect(d / name)
        conn.execute("CREATE TABLE t (x)")
        conn.commit()
        conn.close()
    return make


@dataclass(frozen=True)
class Case:
    """One bad input: how to make the files, the arguments, the code and the line expected."""

    id: str
    make: Callable[[Path], None]
    argv: tuple[str, ...]
    where: str  # a regular expression the stderr line must match
    code: int = 2
    store: str | None = None  # copy the built store to this name first
    warns: str | None = None  # a legal-but-extreme warning line expected before the error


CASES = [
    # ------------------------------------------------------------------ design
    Case("design-output-is-input", _design(), ("design", "d.toml", "-o", "d.toml"),
         r"d\.toml: is an input"),
    Case("design-missing-folder", _design(), ("design", "d.toml", "-o", "nope/x.csv"),
         r"nope/x\.csv: the output folder nope does not exist"),
    Case("design-over-foreign-file", _both(_design(), _file("other.csv", "a = 1\n")),
         ("design", "d.toml", "-o", "other.csv"), r"other\.csv: exists .*--force"),
    Case("design-over-store", _both(_design(), _sqlite("s.sqlite")),
         ("design", "d.toml", "-o", "s.sqlite", "--force"), r"s\.sqlite: is a SQLite database"),
    Case("design-output-not-csv", _design(), ("design", "d.toml", "-o", "sheet.txt"),
         r"sheet\.txt: the output must end in \.csv"),
    Case("design-output-folder", _both(_design(), _dir("out")),
         ("design", "d.toml", "-o", "out"), r"out: is a folder"),
    Case("design-nan-level", _design("[40, 70, 100]", "[40, nan, 100]"), ("design", "d.toml"),
         r"d\.toml, line \d+, key 'factors\.KP\.levels\.1': nan is not a finite number"),
    Case("design-inf-level", _design("[1, 3, 5]", "[1, inf, 5]"), ("design", "d.toml"),
         r"key 'factors\.KI\.levels\.1': inf is not a finite number"),
    Case("design-bool-level", _design("[500, 1000, 1500]", "[true, false, 3]"),
         ("design", "d.toml"), r"key 'factors\.KL\.levels\.0': level must be a number"),
    Case("design-bool-noise", _design("[1350, 4000, 6800]", "[1350, true]"),
         ("design", "d.toml"), r"key 'noise\.feedrate\.levels\.1'"),
    Case("design-control-char-name", _design("[factors.KF]", '[factors."K\\u001bF"]'),
         ("design", "d.toml"), r"not printable"),
    Case("design-empty-name", _design('name = "M5 stage 1"', 'name = ""'),
         ("design", "d.toml"), r"d\.toml, line 3, key 'name': name is empty"),
    Case("design-array-too-small", _design('array = "auto"', 'array = "L8"'),
         ("design", "d.toml"), r"d\.toml, line 21, key 'design\.array': L8\(2\^7\) cannot "
         r"hold 4 factors"),
    Case("design-array-unknown", _design('array = "auto"', 'array = "L99"'),
         ("design", "d.toml"), r"d\.toml, line 21, key 'design\.array': unknown orthogonal"),
    Case("design-replicates-decimal", _design("replicates = 1", "replicates = 2.0"),
         ("design", "d.toml"), r"key 'design\.replicates': a decimal number where a whole"),
    Case("design-missing-file", lambda d: None, ("design", "nope.toml"),
         r"nope\.toml: file not found"),
    Case("design-folder-input", _dir("d.toml"), ("design", "d.toml"), r"d\.toml"),
    # ------------------------------------------------------------------ analyze
    Case("analyze-python-underscore", _csv(GOOD_CSV.replace("1,1,1,2", "1,1,1_0,2")),
         ("analyze", "t.csv"), r"t\.csv, line 2, column 'y1': not a number: '1_0'"),
    Case("analyze-hex", _csv(GOOD_CSV.replace("1,2,3,4", "1,2,0x3,4")),
         ("analyze", "t.csv"), r"t\.csv, line 3, column 'y1': not a number"),
    Case("analyze-overflow", _csv(GOOD_CSV.replace("2,1,5,6", "2,1,5,1e308")),
         ("analyze", "t.csv"), r"t\.csv, line 4, column 'y2': .*too large"),
    Case("analyze-inf", _csv(GOOD_CSV.replace("2,1,5,6", "2,1,inf,6")),
         ("analyze", "t.csv"), r"t\.csv, line 4, column 'y1': .*not a finite"),
    Case("analyze-negative-smaller", _csv(GOOD_CSV.replace("1,2,3,4", "1,2,-3,4")),
         ("analyze", "t.csv"), r"t\.csv: run 2: smaller-the-better .* >= 0"),
    Case("analyze-nominal-zero-spread", _csv(GOOD_CSV.replace("2,1,5,6", "2,1,5,5")),
         ("analyze", "t.csv", "--sn", "nominal"), r"t\.csv: run 3: .*identical"),
    Case("analyze-nominal-zero-spread-raw", _csv(GOOD_CSV.replace("2,1,5,6", "2,1,5,5")),
         ("analyze", "t.csv", "--sn", "nominal", "--anova", "raw"), r"t\.csv: run 3"),
    Case("analyze-nominal-equal-decimals",
         _csv("A,B,y1,y2,y3\n1,1,0.1,0.1,0.1\n1,2,3,4,5\n2,1,5,6,7\n2,2,7,8,9\n"),
         ("analyze", "t.csv", "--sn", "nominal"), r"t\.csv: run 1: the replicates are identical"),
    Case("analyze-extreme-larger", _csv(GOOD_CSV.replace("1,1,1,2", "1,1,1e-200,2")),
         ("analyze", "t.csv", "--sn", "larger"), r"t\.csv: the responses are too extreme",
         warns=r"t\.csv, line 2, column 'y1': response 1e-200 is extreme"),
    Case("analyze-control-char-header", _csv(GOOD_CSV.replace("A,B", "A\x1b[2J,B")),
         ("analyze", "t.csv"), r"t\.csv, line 1: column name .*not printable"),
    Case("analyze-plot-missing-folder", _csv(GOOD_CSV),
         ("analyze", "t.csv", "--plot", "nope/p.png"), r"nope/p\.png: the output folder"),
    Case("analyze-plot-over-foreign", _both(_csv(GOOD_CSV), _file("p.png", "text")),
         ("analyze", "t.csv", "--plot", "p.png"), r"p\.png: exists .*--force"),
    Case("analyze-plot-over-store", _both(_csv(GOOD_CSV), _sqlite("p.svg")),
         ("analyze", "t.csv", "--plot", "p.svg", "--force"), r"p\.svg: is a SQLite"),
    Case("analyze-missing-file", lambda d: None, ("analyze", "nope.csv"), r"nope\.csv"),
    Case("analyze-folder", _dir("t.csv"), ("analyze", "t.csv"), r"t\.csv: is a directory"),
    # ------------------------------------------------------------------ report
    Case("report-over-store", lambda d: None, ("report", "s.sqlite", "-o", "s.sqlite"),
         r"s\.sqlite: is an input", store="s.sqlite"),
    Case("report-default-name-is-store", lambda d: None, ("report", "camp.html"),
         r"camp\.html: the default report name is the store", store="camp.html"),
    Case("report-over-other-store", _sqlite("other.html"),
         ("report", "s.sqlite", "-o", "other.html", "--force"), r"other\.html: is a SQLite",
         store="s.sqlite"),
    Case("report-over-foreign", _file("notes.html", "my notes"),
         ("report", "s.sqlite", "-o", "notes.html"), r"notes\.html: exists .*--force",
         store="s.sqlite"),
    Case("report-missing-folder", lambda d: None, ("report", "s.sqlite", "-o", "no/r.html"),
         r"no/r\.html: the output folder", store="s.sqlite"),
    Case("report-other-format", lambda d: None, ("report", "s.sqlite", "-o", "r.txt"),
         r"r\.txt: the output must end in \.html or \.htm", store="s.sqlite"),
    Case("report-md-as-html", lambda d: None,
         ("report", "s.sqlite", "-o", "r.html", "--format", "md"),
         r"r\.html: the output must end in \.md or \.markdown", store="s.sqlite"),
    Case("report-not-a-store", _file("s.sqlite", "hello"), ("report", "s.sqlite", "-o", "r.html"),
         r"s\.sqlite is not a taguchi-tune campaign store"),
    Case("report-missing-store", lambda d: None, ("report", "s.sqlite", "-o", "r.html"),
         r"store s\.sqlite does not exist"),
    Case("report-foreign-sqlite", _sqlite("s.sqlite"), ("report", "s.sqlite", "-o", "r.html"),
         r"s\.sqlite is a SQLite database but not a taguchi-tune campaign store"),
    # ------------------------------------------------------------------ export / status
    Case("export-over-store", lambda d: None, ("export", "s.sqlite", "-o", "s.json"),
         r"s\.json: is a SQLite", store="s.json"),
    Case("export-over-foreign", _file("e.json", "not json\n"),
         ("export", "s.sqlite", "-o", "e.json"), r"e\.json: exists .*--force", store="s.sqlite"),
    Case("export-missing-folder", lambda d: None, ("export", "s.sqlite", "-o", "no/e.csv"),
         r"no/e\.csv: the output folder", store="s.sqlite"),
    Case("export-bad-extension", lambda d: None, ("export", "s.sqlite", "-o", "e.txt"),
         r"e\.txt: the output must end in \.csv or \.json", store="s.sqlite"),
    Case("status-missing", lambda d: None, ("status", "s.sqlite"), r"store s\.sqlite does not"),
    Case("status-folder", _dir("s.sqlite"), ("status", "s.sqlite"), r"s\.sqlite is a directory"),
    Case("status-text", _file("s.sqlite", "x" * 100), ("status", "s.sqlite"), r"not a SQLite"),
    Case("resume-missing", lambda d: None, ("resume", "s.sqlite"), r"store s\.sqlite does not"),
    Case("run-missing", lambda d: None, ("run", "c.toml"), r"c\.toml"),
    # ------------------------------------------------------------------ run: the campaign
    Case("run-nothing-to-run", _campaign("enabled = true", "enabled = false",
                                         "[doe1]\n", "[doe1]\nenabled = false\n"),
         ("run", "c.toml"), r"c\.toml, line \d+, key 'doe1\.enabled': the campaign plans no "
         r"experiment"),
    Case("run-response-empty", _campaign('response = "y"', 'response = ""'), ("run", "c.toml"),
         r"c\.toml, line 13, key 'quality\.response': response name '' must start"),
    Case("run-response-unknown", _campaign('response = "y"', 'response = "max_folowing_error"'),
         ("run", "c.toml"), r"c\.toml, line 13, key 'quality\.response': the simulator "
         r"backend's axis runs do not report 'max_folowing_error' \(they report y, "
         r"max_following_error"),
    Case("run-response-not-in-machine-runs", _campaign('response = "y"', 'response = "overshoot"'),
         ("run", "c.toml"), r"key 'quality\.response': the simulator backend's machine runs do "
         r"not report 'overshoot'"),
    Case("run-response-analytic", _campaign('response = "y"', 'response = "overshoot"',
                                            text=analytic_paper_text),
         ("run", "c.toml"), r"key 'quality\.response': the analytic backend's axis runs do not "
         r"report 'overshoot' \(they report y\)"),
    Case("run-units-misspelt", _campaign("[doe1]\n", '[units]\npostion = "mm"\n\n[doe1]\n'),
         ("run", "c.toml"), r"c\.toml, line \d+, key 'units\.postion': unknown unit key "
         r"'postion' \(the keys are position, velocity, output and the noise factors: feedrate, "
         r"feedrate_m_per_min\)"),
    Case("run-units-unknown-noise", _campaign("[doe1]\n", '[units]\nload = "kg"\n\n[doe1]\n'),
         ("run", "c.toml"), r"key 'units\.load': unknown unit key 'load'"),
    Case("run-units-empty", _campaign("[doe1]\n", '[units]\nposition = ""\n\n[doe1]\n'),
         ("run", "c.toml"), r"key 'units\.position': a unit is a non-empty text"),
    Case("run-units-escape", _campaign("[doe1]\n",
                                       '[units]\nposition = "m\\u001b[2Jm"\n\n[doe1]\n'),
         ("run", "c.toml"), r"key 'units\.position': unit 'm\\x1b\[2Jm' holds a character "
         r"that is not printable"),
    Case("run-factor-unit-escape", _campaign('unit = "counts"', 'unit = "c\\u001bm"'),
         ("run", "c.toml"), r"key 'factors\.KL\.unit': 'c\\x1bm' holds a character"),
    Case("run-integer-with-resolution",
         _campaign("bounds = [1, 2000]", "bounds = [1, 2000]\nresolution = 0.5"),
         ("run", "c.toml"), r"c\.toml, line 20, key 'factors\.KP': an integer factor steps by 1"),
    Case("run-seed-text", _campaign("seed = 2000", 'seed = "7"'), ("run", "c.toml"),
         r"c\.toml, line 5, key 'seed': text where a number is expected \(got '7'\)"),
    Case("run-integer-text", _campaign("bounds = [1, 2000]", 'bounds = [1, 2000]\ninteger = "yes"'),
         ("run", "c.toml"), r"key 'factors\.KP\.integer': text where true or false is expected"),
    Case("run-stages-decimal", _campaign("max_stages = 4", "max_stages = 4.0"), ("run", "c.toml"),
         r"key 'doe1\.max_stages': a decimal number where a whole number is expected"),
    Case("run-retries-bool", _campaign("seed = 2000", "seed = 2000\nretries = true"),
         ("run", "c.toml"), r"key 'retries': a boolean where a number is expected"),
    Case("run-env-equals", _external('{ "A=B" = "x" }'), ("run", "c.toml"),
         r"c\.toml, line 10, key 'backend\.env': environment variable name 'A=B' may not hold"),
    Case("run-env-nul", _external('{ A = "x\\u0000y" }'), ("run", "c.toml"),
         r"key 'backend\.env': the value of environment variable A holds a NUL byte"),
    Case("run-env-empty-name", _external('{ "" = "x" }'), ("run", "c.toml"),
         r"key 'backend\.env': an environment variable needs a name"),
    Case("run-program-missing", _campaign(EXTERNAL, 'kind = "external"\ncommand = "./rig.py"',
                                          "enabled = true", "enabled = false"),
         ("run", "c.toml"), r"c\.toml, line 9, key 'backend\.command': the external program "
         r".*rig\.py does not exist"),
    Case("run-sheet-folder-missing",
         _campaign('kind = "analytic"', 'kind = "manual"\nsheet = "nodir/sheet.csv"',
                   text=analytic_paper_text),
         ("run", "c.toml"), r"c\.toml, line 9, key 'backend\.sheet': the run sheet's folder "
         r".*nodir does not exist"),
    Case("run-motor-unknown", _campaign('motor = "CSMG-04"', 'motor = "CSMG-99"'),
         ("run", "c.toml"), r"c\.toml, line 44, key 'groups\.II\.motor': axis M5: unknown motor"),
    Case("run-motor-wrong", _campaign('motor = "CSMG-04"', 'motor = "CSMG-02"'),
         ("run", "c.toml"), r"key 'groups\.II\.motor': axis M5 of the Eclipse is a CSMG-04"),
    Case("run-noise-zero", _campaign("feedrate = [1350", "feedrate = [0"), ("run", "c.toml"),
         r"c\.toml, line 58, key 'doe1\.noise': noise feedrate must be positive"),
    Case("run-machine-noise-name", _campaign("feedrate_m_per_min = [", "speed = ["),
         ("run", "c.toml"), r"key 'doe2\.noise': the simulator's machine runs need the noise "
         r"factor 'feedrate_m_per_min'"),
    Case("run-factor-simulator-lacks",
         _campaign("[factors.KF]", "[factors.FF2]\nbounds = [0, 10]\n[factors.KF]",
                   "KF = 100 }", "KF = 100, FF2 = 0 }", "KF = 3 }", "KF = 3, FF2 = 0 }",
                   "KF = [100, 200, 300] }", "KF = [100, 200, 300], FF2 = [0, 1, 2] }",
                   "KF = [0, 100, 200] }", "KF = [0, 100, 200], FF2 = [0, 1, 2] }"),
         ("run", "c.toml"), r"key 'factors\.FF2': the simulator does not know factor\(s\) FF2"),
    Case("run-safety-machine", _campaign("[doe1]\n", "[safety]\nfollowing_error_limit = 9\n\n"
                                         "[doe1]\n"),
         ("run", "c.toml"), r"c\.toml, line \d+, key 'safety': the simulated Eclipse's machine "
         r"runs use"),
    Case("run-array-too-small", _campaign('array = "auto"', 'array = "L4"'), ("run", "c.toml"),
         r"c\.toml, line 60, key 'doe1\.array': L4\(2\^3\) cannot hold 4 factors"),
    Case("run-array-unknown", _campaign('array = "auto"', 'array = "L99"'), ("run", "c.toml"),
         r"key 'doe1\.array': unknown orthogonal array 'L99'"),
    Case("run-strategy-unknown", _campaign('strategy = "taguchi"', 'strategy = "annealing"'),
         ("run", "c.toml"), r"c\.toml, line 59, key 'doe1\.strategy': unknown strategy "
         r"'annealing'"),
    Case("run-strategy-option-unknown", _campaign('vertex = "off"', 'vertex = "off"\nbogus = 1'),
         ("run", "c.toml"), r"c\.toml, line 86, key 'doe1\.options\.bogus': strategy taguchi: "
         r"unknown option bogus \(its options: array, max_stages, "),
    # A peer refuses the Taguchi strategy's keys (unknown keys fail for every strategy).
    Case("run-peer-taguchi-key", _campaign('strategy = "taguchi"', 'strategy = "random"'),
         ("run", "c.toml"), r"c\.toml, line 60, key 'doe1\.array': strategy random: unknown "
         r"option array"),
    # The twin strategy fits servo-period traces: a backend that logs none is refused at load.
    Case("run-twin-manual", _campaign(EXTERNAL, 'kind = "manual"', text=_twin_text),
         ("run", "c.toml"), r"c\.toml, line 57, key 'doe1\.strategy': strategy twin fits the "
         r"servo-period traces of the simulator, linuxcnc or external backend; the manual "
         r"backend logs none"),
    Case("run-twin-analytic", _campaign(EXTERNAL, 'kind = "analytic"', text=_twin_text),
         ("run", "c.toml"), r"c\.toml, line 57, key 'doe1\.strategy': .*the analytic backend "
         r"logs none"),
    Case("run-twin-external", _campaign(EXTERNAL, 'kind = "external"\ncommand = "true"',
                                        text=_twin_text),
         ("run", "c.toml"), r"c\.toml, line \d+, key 'backend\.command': strategy twin "
         r"\(\[doe1\]\) fits the program's servo-period traces: declare the controller law"),
    Case("run-twin-servo-traces-off",
         _campaign("unit_variation = true ", "servo_traces = false\nunit_variation = true ",
                   text=_twin_text),
         ("run", "c.toml"), r"c\.toml, line 10, key 'backend\.servo_traces': strategy twin "
         r"\(\[doe1\]\) fits the servo-period traces: set servo_traces = true or leave it out"),
    # ------------------------------------------------------------------ compare
    Case("compare-utf16", _file("s.toml", STUDY.encode("utf-16")), ("compare", "s.toml"),
         r"s\.toml, line 1: not UTF-8 text \(it looks like UTF-16\)"),
    Case("compare-budget-text", _study("[33]", '["abc"]'), ("compare", "s.toml"),
         r"s\.toml, line 2, key 'budgets\.0': .*integer"),
    Case("compare-budget-number-text", _study("[33]", '["40"]'), ("compare", "s.toml"),
         r"s\.toml, line 2, key 'budgets\.0': text where a number is expected"),
    Case("compare-budgets-not-list", _study("[33]", "123"), ("compare", "s.toml"),
         r"s\.toml, line 2, key 'budgets': .*valid list"),
    Case("compare-budget-nan", _study("[33]", "[nan]"), ("compare", "s.toml"),
         r"s\.toml, line 2, key 'budgets\.0': nan is not a finite number"),
    Case("compare-budget-too-small", _study("[33]", "[5]"), ("compare", "s.toml"),
         r"s\.toml, line 2, key 'budgets\.0': .*greater than or equal to 33"),
    Case("compare-repetitions-text", _study("repetitions = 2", 'repetitions = "ten"'),
         ("compare", "s.toml"), r"s\.toml, line 3, key 'repetitions'"),
    Case("compare-repetitions-decimal", _study("repetitions = 2", "repetitions = 2.5"),
         ("compare", "s.toml"), r"s\.toml, line 3, key 'repetitions': .*fractional"),
    Case("compare-methods-list", _study('[methods.taguchi]\nstrategy = "taguchi"\n',
                                        "methods = [1, 2]\n"),
         ("compare", "s.toml"), r"s\.toml, line 6, key 'methods': .*dictionary"),
    Case("compare-method-not-table", _study('[methods.taguchi]', "[methods]\nx = 5\n"
                                            "[methods.taguchi]"),
         ("compare", "s.toml"), r"s\.toml, line 7, key 'methods\.x': .*dictionary"),
    Case("compare-unknown-key", _study("heldout = 1", "heldout = 1\nrepetiton = 3"),
         ("compare", "s.toml"), r"s\.toml, line 5, key 'repetiton': unknown key"),
    # The twin compared on a campaign whose backend logs no servo-period traces.
    Case("compare-twin-analytic",
         _both(_campaign(text=analytic_paper_text),
               lambda d: (d / "s.toml").write_text(
                   'campaign = "c.toml"\n' + STUDY.replace('[methods.taguchi]\nstrategy = '
                                                           '"taguchi"', '[methods.twin]\n'
                                                           'strategy = "twin"'))),
         ("compare", "s.toml"), r"s\.toml, line 8, key 'methods\.twin\.strategy': strategy twin "
         r"fits the servo-period traces .*the analytic backend logs none"),
    Case("compare-unknown-strategy", _study('strategy = "taguchi"', 'strategy = "annealing"'),
         ("compare", "s.toml"), r"key 'methods\.taguchi\.strategy': unknown strategy"),
    Case("compare-unknown-plant", _study('["M5"]', '["M9"]'), ("compare", "s.toml"),
         r"s\.toml, line 1, key 'plants\.0': plant 'M9' is not an axis"),
    Case("compare-out-is-input", _study(), ("compare", "s.toml", "--out", "s.toml"),
         r"s\.toml: is an input"),
    Case("compare-out-over-store", _both(_study(), _sqlite("c.json")),
         ("compare", "s.toml", "--out", "c.json", "--force"), r"c\.json: is a SQLite"),
    Case("compare-out-other-format", _both(_study(), _file("notes.txt", "my notes\n")),
         ("compare", "s.toml", "--out", "notes.txt"), r"notes\.txt: the output must end in "
         r"\.json"),
    Case("compare-out-over-foreign", _both(_study(), _file("o.json", "my notes\n")),
         ("compare", "s.toml", "--out", "o.json"), r"o\.json: exists .*--force"),
    Case("compare-out-missing-folder", _study(), ("compare", "s.toml", "--out", "no/o.json"),
         r"no/o\.json: the output folder no does not exist"),
    Case("compare-figure-format", _study(), ("compare", "s.toml", "--figure", "f.txt"),
         r"f\.txt: the output must end in \.png, \.svg or \.pdf"),
    Case("compare-figure-missing-folder", _study(),
         ("compare", "s.toml", "--figure", "no/f.png"), r"no/f\.png: the output folder"),
    Case("compare-figure-over-foreign", _both(_study(), _file("f.png", "text")),
         ("compare", "s.toml", "--figure", "f.png"), r"f\.png: exists .*--force"),
    # ------------------------------------------------------------------ simulate
    Case("simulate-csv-missing-folder", lambda d: None,
         ("simulate", "--csv", "no/t.csv"), r"no/t\.csv: the output folder"),
    Case("simulate-csv-not-csv", lambda d: None, ("simulate", "--csv", "t.dat"),
         r"t\.dat: the output must end in \.csv"),
    Case("simulate-csv-over-store", _sqlite("t.csv"),
         ("simulate", "--csv", "t.csv", "--force"), r"t\.csv: is a SQLite"),
    Case("simulate-plot-over-foreign", _file("p.pdf", "text"),
         ("simulate", "--plot", "p.pdf"), r"p\.pdf: exists .*--force"),
    Case("simulate-plot-bad-format", lambda d: None,
         ("simulate", "--plot", "p.gif"), r"unsupported plot format"),
]


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, tmp_path: Path, built_store: Path,
                   monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    if case.store:
        shutil.copy(built_store, tmp_path / case.store)
    case.make(tmp_path)
    before = _snapshot(tmp_path)
    code = main(list(case.argv))
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert code == case.code, captured.err
    if case.warns is not None:  # told first, as it was read; then the one error line
        assert re.search(case.warns, lines.pop(0)), captured.err
    assert len(lines) == 1, captured.err
    label = "error" if case.code == 2 else "failed"
    assert lines[0].startswith(f"taguchi-tune {case.argv[0]}: {label}: "), lines[0]
    assert re.search(case.where, lines[0]), lines[0]
    assert "Traceback" not in captured.err and "\x1b" not in captured.err
    assert _snapshot(tmp_path) == before  # nothing written, not even a writer's lock file


@pytest.mark.parametrize(("error", "code", "label"), [
    (PermissionError(errno.EACCES, "Permission denied", "t.csv"), 2, "error"),
    (IsADirectoryError(errno.EISDIR, "Is a directory", "t.csv"), 2, "error"),
    (FileNotFoundError(errno.ENOENT, "No such file or directory", "t.csv"), 2, "error"),
    (OSError(errno.ENOSPC, "No space left on device", "out.csv"), 1, "failed"),
    (OSError(errno.EIO, "Input/output error"), 1, "failed"),
])
def test_os_errors_become_one_line(error: OSError, code: int, label: str, tmp_path: Path,
                                   monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    # Unreadable inputs cannot be made with chmod when the tests run as root: the error is
    # raised where the file is opened, and the command line turns it into one line.
    import taguchi_tune.io.csvtable as csvtable

    def refuse(*args: object, **kwargs: object) -> None:
        raise error

    monkeypatch.setattr(csvtable, "_read_rows", refuse)
    (tmp_path / "t.csv").write_text(GOOD_CSV)
    assert main(["analyze", str(tmp_path / "t.csv")]) == code
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"taguchi-tune analyze: {label}: ")
    assert error.strerror in lines[0]
    if error.filename:
        assert error.filename in lines[0]


def test_disk_full_while_writing_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    import taguchi_tune.io.output as output

    (tmp_path / "d.toml").write_text(DESIGN)
    (tmp_path / "runs.csv").write_text("old,sheet\n")

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(output.os, "fsync", full)
    code = main(["design", str(tmp_path / "d.toml"), "-o", str(tmp_path / "runs.csv")])
    assert code == 1
    assert "No space left on device" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.toml", "runs.csv"]
    assert (tmp_path / "runs.csv").read_text() == "old,sheet\n"


def test_force_replaces_a_foreign_file_but_never_an_input(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "d.toml").write_text(DESIGN)
    (tmp_path / "other.csv").write_text("a = 1\n")
    assert main(["design", "d.toml", "-o", "other.csv"]) == 2  # not a sheet: kept
    assert (tmp_path / "other.csv").read_text() == "a = 1\n"
    assert main(["design", "d.toml", "-o", "other.csv", "--force"]) == 0
    assert (tmp_path / "other.csv").read_text().startswith("run,")
    assert main(["design", "d.toml", "-o", "d.toml", "--force"]) == 2
    assert (tmp_path / "d.toml").read_text() == DESIGN
    # the sheet is CSV: another extension is refused, with --force too
    assert main(["design", "d.toml", "-o", "other.toml", "--force"]) == 2
    # ... and a .csv of its own kind is replaced
    assert main(["design", "d.toml", "-o", "runs.csv"]) == 0
    assert main(["design", "d.toml", "-o", "runs.csv", "--layout", "wide"]) == 0
    assert (tmp_path / "runs.csv").read_text().startswith("run,KP")


@pytest.mark.parametrize("command", ["status", "report", "resume", "export"])
def test_unreadable_store_is_one_line(command: str, tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    import taguchi_tune.campaign._schema as schema

    store = tmp_path / "s.sqlite"
    store.write_bytes(b"")

    def refuse(path: str) -> None:
        raise PermissionError(errno.EACCES, "Permission denied", path)

    monkeypatch.setattr(schema, "check_header", refuse)
    argv = {"status": ["status", str(store)], "resume": ["resume", str(store)],
            "report": ["report", str(store), "-o", str(tmp_path / "r.html")],
            "export": ["export", str(store), "-o", str(tmp_path / "e.csv")]}[command]
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f"taguchi-tune {command}: error: {store}: Permission denied"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.sqlite"]
