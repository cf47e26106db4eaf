"""What the twin reads, what it refuses, and ``taguchi-tune twin`` (docs/twin.md §4-5)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from twin_stores import CONFIG, write_store

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.simulator import SimulatorBackend
from taguchi_tune.cli import main
from taguchi_tune.errors import InputError
from taguchi_tune.twin import Law, apply_law, read_traces


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_store(tmp_path_factory.mktemp("twin") / "x.sqlite")


def _edited(tmp_path: Path, edit: object) -> Path:
    return write_store(tmp_path / "bad.sqlite", edit=edit)  # type: ignore[arg-type]


def test_reads_what_the_backend_logged(store: Path) -> None:
    tr = read_traces(store)
    assert tr.axis == "X" and tr.backend == "linuxcnc" and tr.law.name == "linuxcnc_pid"
    assert len(tr.moves) == 27 and tr.ts_s == pytest.approx(1e-3) and tr.log_every == 50
    assert tr.position_unit == "mm" and tr.output_unit == "mm/s" and tr.fe_limit == 2.0
    assert tr.factor_map == {"Pgain": "Pgain", "FF1": "FF1"}


@pytest.mark.parametrize(("edit", "message"), [
    (lambda key, t: t["X.feedback"].__setitem__(100, np.nan),
     "trace X.feedback holds a NaN or infinity at period 100"),
    (lambda key, t: t.update({k: np.delete(v, 50) for k, v in t.items()}),
     "periods in the traces but"),
    (lambda key, t: t.pop("X.feedback"), "no trace X.feedback"),
    (lambda key, t: t.update({"X.output": t["X.output"][:-1]}), "differ in length"),
])
def test_damaged_traces_are_refused(tmp_path: Path, edit: object, message: str) -> None:
    path = _edited(tmp_path, lambda key, t: edit(key, t) if key.endswith("r2/n2") else None)
    with pytest.raises(InputError, match=message) as info:
        read_traces(path)
    assert "doe1/X/s1/r2/n2" in str(info.value)


def test_unknown_axis_and_backend(store: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="unknown axis 'Y'"):
        read_traces(store, "Y")
    config = {**CONFIG, "backend": {"kind": "external", "command": ["x"]}}
    other = write_store(tmp_path / "ext.sqlite", config=config)
    with pytest.raises(InputError, match="the external program declares no controller law"):
        read_traces(other)
    config = {**CONFIG, "backend": {"kind": "manual"}}
    manual = write_store(tmp_path / "manual.sqlite", config=config)
    with pytest.raises(InputError, match="not of the manual backend"):
        read_traces(manual)


def test_simulator_logs_servo_period_traces_when_asked() -> None:
    request = ExperimentRequest(key="k", axes=("M5",),
                                gains={"M5": {"KP": 120.0, "KI": 2.0, "KL": 500.0, "KF": 900.0}},
                                noise={"feedrate": 4000.0})
    plain = next(SimulatorBackend(seed=1).iter_results([request]))[1]
    assert plain.traces is not None and "M5.feedback" not in plain.traces
    (_, out), = SimulatorBackend(seed=1, servo_traces=True).iter_results([request])
    assert out.traces is not None
    cmd, fb, dac = (out.traces[f"M5.{n}"] for n in ("command", "feedback", "output"))
    assert cmd.size == fb.size == dac.size == out.metrics["servo_periods_logged"]
    assert out.metrics["motion_s"] == pytest.approx(cmd.size * 1e-3)
    # What a real backend would log: the paper's filter replays the DAC words exactly.
    law = Law("mmc", {"KP": 120.0, "KI": 2.0, "KL": 500.0, "KF": 900.0})
    assert np.array_equal(apply_law(law, cmd, fb, 1e-3), dac)
    assert out.y == plain.y  # the same run


def test_cli_prints_parameters_quality_and_draws(store: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    figure = tmp_path / "twin.png"
    assert main(["twin", str(store), "--figure", str(figure)]) == 0
    out = capsys.readouterr().out
    assert "linuxcnc_pid law on a velocity model" in out
    assert "mm/s per mm/s" in out and "fit: ok: held-out following-error NRMSE" in out
    assert figure.read_bytes().startswith(b"\x89PNG")
    assert main(["twin", str(store), "--axis", "X", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["quality"]["ok"] is True and doc["law"] == "linuxcnc_pid"
    assert {p["name"] for p in doc["parameters"] if p["fitted"]} >= {"gain", "tau1"}


def test_cli_bad_input_is_one_line_and_writes_nothing(store: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    figure = tmp_path / "f.png"
    assert main(["twin", str(store), "--axis", "Z", "--figure", str(figure)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown axis 'Z'" in err[0]
    assert not figure.exists()
    bad = _edited(tmp_path, lambda key, t: t["X.command"].__setitem__(3, np.inf))
    assert main(["twin", str(bad), "--figure", str(figure)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "NaN or infinity" in err[0]
    assert not figure.exists()
    assert main(["twin", str(tmp_path / "missing.sqlite")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_tripped_move_is_neither_fitted_nor_law_checked(tmp_path: Path) -> None:
    from taguchi_tune.twin import fit_twin

    key = "doe1/X/s1/r2/n2"
    twin = fit_twin(write_store(tmp_path / "trip.sqlite", tripped=frozenset({key})))
    assert twin.ok, twin.quality.reason
    assert key not in {m.key for m in twin.quality.moves}


def test_servo_period_traces_are_drawn_on_their_own_time_base() -> None:
    # The 50 ms log ("t", the errors) and the servo-period command and feedback of one run:
    # each trace gets its own sample times, so the command ends at the stroke's end (not at
    # its first 45 ms), and feedback is never derived from traces logged at other rates.
    from taguchi_tune.backends.simulator import servo_period_s
    from taguchi_tune.backends.traces import TraceNames
    from taguchi_tune.control import Gains
    from taguchi_tune.plant import AxisRequest

    period = servo_period_s()
    assert AxisRequest(motor="CSMG-04", gains=Gains(80, 4, 800, 100)).ts_s == period == 1e-3
    request = ExperimentRequest(key="k", axes=("M5",),
                                gains={"M5": {"KP": 120.0, "KI": 2.0, "KL": 500.0, "KF": 900.0}},
                                noise={"feedrate": 4000.0})
    backend = SimulatorBackend(seed=1, servo_traces=True)
    (_, out), = backend.iter_results([request])
    assert out.traces is not None
    names = TraceNames.of(backend.describe())
    cmd = names.signal(out.traces, "M5", "command")
    fb = names.signal(out.traces, "M5", "feedback")
    err = names.signal(out.traces, "M5", "following_error")
    assert cmd is not None and fb is not None and err is not None
    assert len(fb) == len(cmd) != len(err)
    t_cmd, seconds = names.time(out.traces, len(cmd))
    t_err, _ = names.time(out.traces, len(err))
    assert seconds and t_cmd[-1] == pytest.approx(out.metrics["motion_s"] - period)
    assert np.array_equal(t_err, out.traces["t"])
    assert cmd.max() > 50 * np.abs(err).max()  # the whole stroke, in counts
    # A store written before the servo traces were described: no period, no feedback name.
    old = TraceNames.of({"traces": {"t": {"role": "time"}, "{axis}.command": {"role": "command"},
                                    "{axis}.position_error": {"role": "following_error"}}})
    assert old.signal(out.traces, "M5", "feedback") is None  # 50 ms error, 1 ms command
    t_old, _ = old.time(out.traces, len(cmd))
    assert t_old[0] == 0.0 and t_old[-1] == pytest.approx(out.traces["t"][-1])
