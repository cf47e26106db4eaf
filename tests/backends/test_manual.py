"""The manual backend: run sheet out, measurements in, and the stop-and-resume flow."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from conformance import sample_requests

from taguchi_tune.backends import ExperimentRequest
from taguchi_tune.backends.manual import (
    ManualBackend,
    MeasurementsNeeded,
    read_measurements,
    write_sheet,
)
from taguchi_tune.errors import InputError, RuntimeFailure

# The paper's Table 3, rows 1-3 at the three feedrates (y at f_L, f_M, f_H).
TABLE3 = {1: (0.052, 0.063, 0.078), 2: (0.049, 0.057, 0.070), 3: (0.043, 0.052, 0.065)}
LEVELS = {1: (40, 1, 500, 100), 2: (40, 3, 1000, 200), 3: (40, 5, 1500, 300)}
FEEDRATES = (1350.0, 4000.0, 6800.0)


def table3_requests() -> list[ExperimentRequest]:
    return [
        ExperimentRequest(
            key=f"doe1/M5/s1/r{row}/f{j + 1}", axes=("M5",), noise={"feedrate": f},
            gains={"M5": dict(zip(("KP", "KI", "KL", "KF"), LEVELS[row], strict=True))},
        )
        for row in LEVELS
        for j, f in enumerate(FEEDRATES)
    ]


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def fill(path: Path, values: dict[str, str], column: str = "y") -> None:
    rows = read_rows(path)
    for row in rows:
        if row["key"] in values:
            row[column] = values[row["key"]]
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def test_the_sheet_lists_each_experiment_with_physical_values(tmp_path):
    sheet = write_sheet(tmp_path / "s.csv", table3_requests())
    rows = read_rows(sheet)
    assert list(rows[0]) == ["key", "axis", "mode", "KP", "KI", "KL", "KF", "feedrate", "y",
                             "status", "note"]
    assert len(rows) == 9
    assert rows[5] == {"key": "doe1/M5/s1/r2/f3", "axis": "M5", "mode": "axis", "KP": "40",
                       "KI": "3", "KL": "1000", "KF": "200", "feedrate": "6800", "y": "",
                       "status": "", "note": ""}


def test_ask_fill_resume_flow(tmp_path):
    requests = table3_requests()
    backend = ManualBackend(tmp_path / "runsheet.csv")
    got = []
    with pytest.raises(MeasurementsNeeded) as info:
        backend.run_batch(requests, on_result=lambda i, o: got.append(i))
    assert got == []
    assert isinstance(info.value, RuntimeFailure)
    assert info.value.sheet_path == tmp_path / "runsheet.csv"
    assert len(info.value.keys) == 9
    assert "fill in the y column of" in str(info.value)

    # The person measures rows 1 and 2 (six runs) and marks one run tripped.
    measured = {f"doe1/M5/s1/r{row}/f{j + 1}": str(TABLE3[row][j]) for row in (1, 2)
                for j in range(3)}
    fill(backend.sheet_path, measured)
    fill(backend.sheet_path, {"doe1/M5/s1/r3/f3": "tripped"}, column="status")
    fill(backend.sheet_path, {"doe1/M5/s1/r3/f3": "FE limit at top of stroke"}, column="note")
    results = {}
    with pytest.raises(MeasurementsNeeded) as info:
        for index, outcome in backend.iter_results(requests):
            results[requests[index].key] = outcome
    assert info.value.keys == ("doe1/M5/s1/r3/f1", "doe1/M5/s1/r3/f2")
    assert {k: o.y for k, o in results.items() if o.status == "done"} == {
        k: float(v) for k, v in measured.items()
    }
    assert results["doe1/M5/s1/r3/f3"].status == "tripped"
    assert results["doe1/M5/s1/r3/f3"].message == "FE limit at top of stroke"
    assert read_rows(backend.sheet_path)[0]["y"] == "0.052"  # the person's entries are kept

    # The engine recorded those seven; on resume it asks only for the two still pending.
    fill(backend.sheet_path, {"doe1/M5/s1/r3/f1": "0.043", "doe1/M5/s1/r3/f2": "0.052"})
    pending = [r for r in requests if r.key in info.value.keys]
    outcomes = backend.run_batch(pending)
    assert [o.y for o in outcomes] == [0.043, 0.052]

    # The next stage's batch: the old sheet is kept aside, a new one written.
    nxt = [ExperimentRequest(key="doe1/M5/s2/r1/f1", axes=("M5",), gains={"M5": {"KP": 70}},
                             noise={"feedrate": 1350.0})]
    with pytest.raises(MeasurementsNeeded):
        backend.run_batch(nxt)
    assert [r["key"] for r in read_rows(tmp_path / "runsheet.1.csv")][0] == "doe1/M5/s1/r1/f1"
    assert [r["key"] for r in read_rows(backend.sheet_path)] == ["doe1/M5/s2/r1/f1"]


def test_a_multi_axis_experiment_is_measured_per_axis(tmp_path):
    machine = sample_requests()[3]
    sheet = write_sheet(tmp_path / "s.csv", [machine])
    assert [r["axis"] for r in read_rows(sheet)] == ["M4", "M5"]
    rows = read_rows(sheet)
    rows[0]["y"] = "0.02"
    with sheet.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    with pytest.raises(InputError, match=r"s.csv, line 3, column 'y': missing y for experiment"):
        read_measurements(sheet, [machine])
    rows[1]["y"] = "0.04"
    with sheet.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (outcome,) = read_measurements(sheet, [machine]).values()
    assert outcome.y_axes == {"M4": 0.02, "M5": 0.04} and outcome.y == pytest.approx(0.03)


@pytest.mark.parametrize(
    ("line", "where", "message"),
    [
        ("doe1/M5/s1/r1/f1,M5,-0.01", "line 2, column 'y'", "y must not be negative"),
        ("doe1/M5/s1/r1/f1,M5,0.o5", "line 2, column 'y'", "y is not a number: '0.o5'"),
        ("doe1/M5/s1/r1/f1,M5,inf", "line 2, column 'y'", "y must be finite"),
        ("doe1/M5/s1/r9/f1,M5,0.05", "line 2, column 'key'", "unknown experiment key"),
        ("doe1/M5/s1/r1/f1,M7,0.05", "line 2, column 'axis'", "axis 'M7' is not run"),
        (",M5,0.05", "line 2, column 'key'", "key is empty"),
    ],
)
def test_bad_rows_name_file_line_and_column(tmp_path, line, where, message):
    sheet = tmp_path / "s.csv"
    sheet.write_text(f"key,axis,y\n{line}\n")
    with pytest.raises(InputError) as info:
        read_measurements(sheet, table3_requests())
    assert str(info.value).startswith(f"{sheet}, {where}: {message}")


def test_missing_y_is_an_error_when_all_are_required(tmp_path):
    sheet = write_sheet(tmp_path / "s.csv", table3_requests())
    assert read_measurements(sheet, table3_requests()) == {}
    with pytest.raises(InputError, match="line 2, column 'y': missing y"):
        read_measurements(sheet, table3_requests(), require_all=True)


def test_duplicate_rows_unknown_status_and_missing_columns(tmp_path):
    sheet = tmp_path / "s.csv"
    sheet.write_text("key,axis,y\ndoe1/M5/s1/r1/f1,M5,0.1\ndoe1/M5/s1/r1/f1,M5,0.2\n")
    with pytest.raises(InputError, match="line 3, column 'key': .* appears twice"):
        read_measurements(sheet)
    sheet.write_text("key,y,status\nk,0.1,broken\n")
    with pytest.raises(InputError, match="column 'status': unknown status 'broken'"):
        read_measurements(sheet)
    sheet.write_text("key,value\nk,0.1\n")
    with pytest.raises(InputError, match="line 1: run sheet has no 'y' column"):
        read_measurements(sheet)
    with pytest.raises(InputError, match="run sheet not found"):
        read_measurements(tmp_path / "none.csv")


def test_spreadsheet_exports_semicolons_decimal_commas_bom_blank_lines(tmp_path):
    sheet = tmp_path / "s.csv"
    sheet.write_bytes("\ufeffkey;axis;y\n\ndoe1/M5/s1/r1/f1;M5;0,052\n;;\n".encode())
    (outcome,) = read_measurements(sheet, table3_requests()).values()
    assert outcome.y == 0.052


def test_sheet_output_rules(tmp_path: Path) -> None:
    # The sheet goes through the safe-output rules: no folder is created, a file that is not
    # a CSV sheet (the campaign file, a store) is never replaced, and no temporary file stays.
    with pytest.raises(InputError, match="does not exist"):
        write_sheet(tmp_path / "missing" / "sheet.csv", table3_requests())
    assert not (tmp_path / "missing").exists()
    campaign = tmp_path / "camp.toml"
    campaign.write_text('name = "x"\n')
    with pytest.raises(InputError, match="not a CSV file"):
        write_sheet(campaign, table3_requests())
    assert campaign.read_text() == 'name = "x"\n'
    sheet = write_sheet(tmp_path / "sheet.csv", table3_requests())
    write_sheet(sheet, table3_requests()[:3])  # its own sheet is rewritten
    assert len(read_rows(sheet)) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camp.toml", "sheet.csv"]
