"""``simulate --machine eclipse`` through simulate_cli: gains file, JSON document, errors."""

import argparse
import json

import pytest

from taguchi_tune.cli._simulate_machine import load_machine_gains, simulate_cli
from taguchi_tune.errors import InputError


def _args(**kw):
    base = dict(gains_file=None, feedrate=[2.4], json=True, csv=None, plot=None)
    base.update(kw)
    return argparse.Namespace(**base)


def test_gains_file_overrides_table1(tmp_path):
    f = tmp_path / "gains.toml"
    f.write_text("[M5]\nKP = 200\nKI = 1\nKL = 500\nKF = 1300\n")
    gains = load_machine_gains(str(f))
    assert gains["M5"].as_tuple()[:4] == (200, 1, 500, 1300)
    assert gains["M4"].as_tuple()[:4] == (80, 4, 800, 100)


def test_bad_gains_file_names_key_and_line(tmp_path):
    f = tmp_path / "gains.toml"
    f.write_text("[M5]\nKP = 200\nKI = 1\nKL = 500\nKF = 1300\nKX = 2\n")
    with pytest.raises(InputError) as info:
        load_machine_gains(str(f))
    assert "line 6" in str(info.value) and "M5.KX" in str(info.value)
    f.write_text("[M9]\nKP = 1\n")
    with pytest.raises(InputError, match="M9"):
        load_machine_gains(str(f))


def test_json_document(tmp_path, capsys):
    csv = tmp_path / "traces.csv"
    plot = tmp_path / "machine.png"
    assert simulate_cli(_args(csv=str(csv), plot=str(plot))) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["machine"] == "eclipse"
    assert [r["axis"] for r in doc["results"]] == [f"M{i}" for i in range(1, 9)]
    row = doc["results"][0]
    assert row["feedrate"] == 2.4 and row["status"] in ("ok", "tripped")
    assert row["y"] > 0 and row["max_following_error"] >= row["rms_following_error"]
    assert set(doc["sn"]) == {f"M{i}" for i in range(1, 9)}
    assert doc["contour_error_mm"]["2.4"]["max"] > 0
    assert csv.stat().st_size > 0 and plot.stat().st_size > 0


def test_bad_feedrate_is_input_error():
    with pytest.raises(InputError):
        simulate_cli(_args(feedrate=[0.0]))
