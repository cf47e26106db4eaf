"""``taguchi-tune simulate``: the JSON contract, files, and one-line errors with exit code 2."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from taguchi_tune.cli import main


def test_json_contract(capsys) -> None:
    assert main(["simulate", "--gains", "KP=200,KI=1,KL=500,KF=1300", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["machine"] == "axis"
    assert [r["feedrate"] for r in doc["results"]] == [1350, 4000, 6800]
    for r in doc["results"]:
        assert r["axis"] == "M5" and r["status"] == "ok"
        assert 0 < r["y"] < 0.04
        assert r["max_following_error"] >= r["rms_following_error"] > 0
    # The paper's final M5 gains: about 36.6 dB, held by the low-speed floor at 1350
    # (docs/plant-model.md §5); the Table 1 gains give about 29 dB.
    assert set(doc["sn"]) == {"M5"} and doc["sn"]["M5"] > 34


def test_a_limit_cycle_scores_well_and_is_not_at_rest(capsys) -> None:
    # docs/results.md, "M2's best-known is a limit cycle": a small y at every feedrate, and
    # the error swinging more than its largest value during the move with the command still.
    gains = "KP=101,KI=18,KL=4144,KF=2250"
    assert main(["simulate", "--motor", "CSMG-06", "--gains", gains, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for r in doc["results"]:
        assert r["y"] < 0.08 and r["not_at_rest"] is True
        assert r["rest_swing"] > r["max_following_error"]
    assert main(["simulate", "--motor", "CSMG-06", "--gains", gains]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[-2:] == ["at", "rest"]
    assert [line.split()[-1] for line in lines[2:5]] == ["no", "no", "no"]


def test_defaults_are_table1_and_motor_picks_the_axis(capsys) -> None:
    assert main(["simulate", "--motor", "CSMG-02", "--feedrate", "4000", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["gains"] == {"KP": 60, "KI": 2, "KL": 1000, "KF": 3, "KD": 0}
    assert [r["axis"] for r in doc["results"]] == ["M7"]


def test_text_output_csv_and_plot(tmp_path, capsys) -> None:
    csv = tmp_path / "traces.csv"
    png = tmp_path / "fig6.png"
    assert main(["simulate", "--feedrate", "1350", "6800", "--csv", str(csv),
                 "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "S/N" in out and "1350" in out
    frame = pd.read_csv(csv)
    assert set(frame["feedrate"]) == {1350.0, 6800.0}
    assert {"t_s", "command", "position", "following_error"} <= set(frame.columns)
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("argv,message", [
    (["--gains", "KP=abc"], "malformed gain"),
    (["--gains", "KX=1"], "malformed gain"),
    (["--motor", "CSMG-99"], "unknown motor"),
    (["--feedrate", "-5"], "feedrate"),
    (["--gains", "KL=-3"], "KL"),
])
def test_bad_input_is_one_line_exit_2(argv, message, capsys) -> None:
    assert main(["simulate", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_eclipse_machine_is_delegated(capsys, monkeypatch) -> None:
    import taguchi_tune.cli._simulate_machine as machine

    seen = {}
    monkeypatch.setattr(machine, "simulate_cli", lambda args: seen.setdefault("m", args) and 0)
    assert main(["simulate", "--machine", "eclipse", "--feedrate", "0.6"]) == 0
    assert seen["m"].feedrate == [0.6] and seen["m"].machine == "eclipse"


def test_eclipse_follows_a_user_path_from_csv(tmp_path, capsys) -> None:
    path = tmp_path / "poses.csv"
    path.write_text("x,y,z,tilt\n-50,0,400,0\n-20,0,400,0\n-20,30,400,10\n")
    assert main(["simulate", "--machine", "eclipse", "--path", str(path), "--feedrate", "1.2",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["machine"] == "eclipse"
    assert {r["axis"] for r in doc["results"]} == {f"M{i}" for i in range(1, 9)}
    assert all(r["status"] == "ok" for r in doc["results"])


def test_a_path_outside_the_workspace_names_the_line(tmp_path, capsys) -> None:
    path = tmp_path / "poses.csv"
    path.write_text("x,y,z,tilt\n-50,0,400,0\n-50,0,-950,0\n")
    assert main(["simulate", "--machine", "eclipse", "--path", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}, line 3" in err and err.count("\n") == 1
