"""The INI reader / writer and the HAL ``setp`` references (no HAL started)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from taguchi_tune.backends.linuxcnc import LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._ini import (
    IniFile,
    format_value,
    hal_references,
    parse_ref,
    read_ini,
    write_ini,
)
from taguchi_tune.backends.linuxcnc._machine import MachineIni, ferror_limit
from taguchi_tune.errors import InputError

MILL = Path(__file__).with_name("mill")

TEXT = (
    "# machine\r\n"
    "[JOINT_0]\r\n"
    "   # P = 5   (an indented comment)\r\n"
    "P = 12.5\r\n"
    "P = 99\r\n"
    "  FF1   =   0.95  \r\n"
    "p = 4\r\n"
    "[HAL]\r\n"
    "HALFILE = a.hal\r\n"
    "HALFILE = b.hal\r\n"
)


def test_lookup_is_first_occurrence_case_sensitive_and_skips_comments() -> None:
    # As LinuxCNC 2.9's halcmd substitutes [JOINT_0]P (checked by hand with halcmd -i).
    ini = IniFile(TEXT)
    assert ini.get("JOINT_0", "P") == "12.5"
    assert ini.get("JOINT_0", "p") == "4"
    assert ini.get("JOINT_0", "FF1") == "0.95"
    assert ini.get("joint_0", "P") is None
    assert ini.get_all("HAL", "HALFILE") == ["a.hal", "b.hal"]
    assert ini.line_of("JOINT_0", "P") == 4


def test_writing_changes_only_the_first_value_and_keeps_every_other_byte() -> None:
    ini = IniFile(TEXT)
    new = ini.with_values({("JOINT_0", "P"): "35", ("JOINT_0", "FF1"): "1"})
    old_lines, new_lines = TEXT.splitlines(keepends=True), new.splitlines(keepends=True)
    assert len(old_lines) == len(new_lines)
    changed = [i for i, (a, b) in enumerate(zip(old_lines, new_lines, strict=True)) if a != b]
    assert changed == [3, 5]
    assert new_lines[3] == "P = 35\r\n"
    assert new_lines[4] == "P = 99\r\n"
    assert new_lines[5] == "  FF1   =   1  \r\n"
    assert IniFile(new).get("JOINT_0", "P") == "35"


def test_references_as_halcmd_writes_them() -> None:
    assert str(parse_ref("[JOINT_0]P")) == "[JOINT_0]P"
    assert str(parse_ref("[JOINT_0](FF1)")) == "[JOINT_0]FF1"
    assert parse_ref("20") is None and parse_ref("[JOINT_0]") is None
    refs = hal_references([MILL / "mill.hal"])
    assert str(refs["pid.x.Pgain"]) == "[JOINT_0]P"
    assert refs["pid.x.maxoutput"].key == "MAX_OUTPUT"
    assert "drive.x.gain" not in refs


@pytest.mark.parametrize("value", [20.0, 0.95, 1 / 3, 1e-5, 33.300000000000004, -2.0])
def test_values_are_written_so_strtod_reads_them_back_exactly(value: float) -> None:
    assert float(format_value(value)) == value


def test_write_is_atomic_with_a_backup_and_keeps_the_mode(tmp_path: Path) -> None:
    path = tmp_path / "mill.ini"
    path.write_bytes(TEXT.encode())
    os.chmod(path, 0o640)
    backup = write_ini(path, "new\n")
    assert backup.read_bytes() == TEXT.encode()
    assert path.read_text() == "new\n"
    assert oct(path.stat().st_mode & 0o777) == "0o640"
    assert write_ini(path, "newer\n") != backup  # a second backup never overwrites the first
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_the_mill_ini_maps_each_gain_and_limit() -> None:
    options = LinuxCNCOptions.model_validate({
        "kind": "linuxcnc", "ini": "mill.ini", "hal_files": ["mill.hal"],
        "axes": {"X": {"pid": "pid.x"}}})
    machine = MachineIni.load(options, MILL)
    assert machine.section("X") == "JOINT_0"
    assert machine.initial("X", {"Pgain": "Pgain", "FF1": "FF1"}) == {"Pgain": 20.0,
                                                                       "FF1": 0.9}
    assert machine.travel("X")[:2] == (-1.0, 250.0)  # type: ignore[index]
    # LinuxCNC's limit: FERROR * v / MAX_VELOCITY, never below MIN_FERROR.
    assert machine.limit_at("X", 0.0)[0] == 1.0  # type: ignore[index]
    assert machine.limit_at("X", 50.0)[0] == 1.5  # type: ignore[index]
    assert machine.limit_at("X", 100.0)[0] == 3.0  # type: ignore[index]
    assert ferror_limit(3.0, None, 10.0, None) == 3.0


def test_a_value_that_is_no_number_names_file_line_and_key(tmp_path: Path) -> None:
    path = tmp_path / "m.ini"
    path.write_text("[JOINT_0]\nP = 20 # inline comments are part of the value\n")
    with pytest.raises(InputError, match=r"m.ini:2: \[JOINT_0\]P = '20 # inline"):
        read_ini(path).number("JOINT_0", "P")
