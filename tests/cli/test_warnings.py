"""Legal but extreme values: used, and told as one ``warning:`` line each (docs/errors.md)."""

from __future__ import annotations

import json
import re
import warnings

import pytest
from paper_campaign import paper_campaign_text

from taguchi_tune.cli import main
from taguchi_tune.doe.sn import sn_ratio
from taguchi_tune.errors import ExtremeValueWarning
from taguchi_tune.io.tomlfile import TomlDocument


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if ": warning: " in line]


def test_an_extreme_response_is_analysed_and_named_by_file_line_and_column(tmp_path, capsys):
    table = tmp_path / "t.csv"
    table.write_text("A,B,y1,y2\n1,1,1,2\n1,2,3e20,4\n2,1,5,6\n2,2,7,8\n")
    code = main(["analyze", str(table), "--json"])
    captured = capsys.readouterr()
    assert code == 0
    lines = captured.err.splitlines()
    assert lines[0] == (f"taguchi-tune analyze: warning: {table}, line 3, column 'y1': response "
                        "3e+20 is extreme (magnitude outside 1e-15 to 1e15): used as given; "
                        "check its unit")
    # The run's S/N (about -407 dB) is extreme too, and named by its run.
    assert re.fullmatch(r"taguchi-tune analyze: warning: run 2: S/N -4\d\d\.\d dB is extreme .*",
                        lines[1])
    assert len(lines) == 2
    assert len(json.loads(captured.out)["runs"]) == 4  # the analysis is all there


def test_a_nominal_spread_at_the_limit_of_precision_is_told_by_run(tmp_path, capsys):
    table = tmp_path / "t.csv"
    table.write_text("A,y1,y2\n1,10,10.000000000001\n2,5,6\n")
    assert main(["analyze", str(table), "--sn", "nominal"]) == 0
    [line] = _warnings(capsys.readouterr().err)
    assert line.startswith("taguchi-tune analyze: warning: run 1: S/N 2")
    assert "is extreme (beyond +-200 dB" in line


def test_ordinary_data_gives_no_warning(tmp_path, capsys):
    table = tmp_path / "t.csv"
    table.write_text("A,B,y1,y2\n1,1,1,2\n1,2,3,4\n2,1,5,6\n2,2,7,8\n")
    assert main(["analyze", str(table)]) == 0
    assert capsys.readouterr().err == ""


def test_a_campaign_with_extreme_values_warns_before_it_runs_and_then_runs(tmp_path, capsys):
    campaign = tmp_path / "c.toml"
    campaign.write_text(paper_campaign_text(**{
        "max_stages = 4": "max_stages = 1",
        "enabled = true": "enabled = false",
        "bounds = [0, 4000]": "bounds = [0, 1e20]",
        "noise = { feedrate = [1350, 4000, 6800] }": "noise = { feedrate = [1350, 4000, 40000] }",
    }))
    code = main(["run", str(campaign), "--quiet", "--json"])
    captured = capsys.readouterr()
    assert code == 0
    lines = _warnings(captured.err)
    assert lines[0].startswith(f"taguchi-tune run: warning: {campaign}, line ")
    assert "key 'factors.KF.bounds.1': value 1e+20 is extreme" in lines[0]
    speed = [line for line in lines[1:] if "feedrate 40000 pulse/50 ms is 117% of the" in line]
    assert [line.split(": ")[2] for line in speed] == ["axis M2", "axis M5", "axis M7"]
    assert len(lines) == 4  # each told once, not once per experiment
    assert json.loads(captured.out)["complete"] is True


def test_python_callers_get_ordinary_warnings_they_can_turn_into_errors(tmp_path):
    with pytest.warns(ExtremeValueWarning, match="key 'factors.KP.bounds.1'"):
        TomlDocument.parse("[factors.KP]\nbounds = [1, 2e16]\n", "c.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TomlDocument.parse("seed = 18446744073709551\n[backend]\nunit_seed = 1e17\n", "c.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExtremeValueWarning)
        with pytest.raises(ExtremeValueWarning, match="S/N .* dB is extreme"):
            sn_ratio([1e-12, 2e-12])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert sn_ratio([0.02, 0.03]) == pytest.approx(31.87, abs=0.01)  # -10 log10(6.5e-4)


def test_a_library_warning_is_one_escaped_line_without_its_source(monkeypatch, capsys):
    # No raw Python warning reaches the user: not the file and line of the library that
    # raised it, not its control characters.
    import taguchi_tune.cli.arrays as arrays

    real = arrays._list

    def noisy(args):
        for _ in range(2):  # told once
            warnings.warn("Glyph 27 (\x1b) missing from font(s) DejaVu Sans.", UserWarning,
                          stacklevel=1)
        return real(args)

    monkeypatch.setattr(arrays, "_list", noisy)
    assert main(["arrays"]) == 0
    err = capsys.readouterr().err
    assert err.splitlines() == ["taguchi-tune arrays: warning: UserWarning: Glyph 27 (\\x1b) "
                                "missing from font(s) DejaVu Sans."]
