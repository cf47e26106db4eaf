"""Tuned gains back into the machine: the INI's ``[JOINT_n]`` keys, or HAL ``setp`` lines.

``taguchi-tune apply STORE --ini mill.ini`` (docs/linuxcnc.md) writes each axis's final gains
into the INI keys its HAL reads them from (``setp pid.x.Pgain [JOINT_0]P``, or the axis's
``ini_keys``, or a mapping given on the command line), keeping every other line, after a
backup, atomically; ``--hal`` prints ``setp`` lines for a HAL-only setup. Nothing is written
when any gain has no INI key.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from taguchi_tune.backends.linuxcnc._ini import (
    IniRef,
    format_value,
    halfiles,
    parse_ref,
    read_ini,
    write_ini,
)
from taguchi_tune.backends.linuxcnc._machine import MachineIni
from taguchi_tune.backends.linuxcnc._options import LinuxCNCOptions
from taguchi_tune.errors import InputError

__all__ = ["IniUpdate", "plan_ini_update", "apply_ini_update", "hal_setp_lines", "parse_mapping"]


@dataclass(frozen=True)
class IniUpdate:
    """What ``apply --ini`` changes: the INI's path, old and new text, and each change."""

    path: Path
    old: str
    new: str
    changes: tuple[tuple[str, str, str, str], ...]  # (pin, "[SECTION]KEY", old, new)

    def diff(self) -> str:
        """A unified diff of the INI, as ``diff -u`` prints it."""
        name = str(self.path)
        return "".join(difflib.unified_diff(self.old.splitlines(keepends=True),
                                            self.new.splitlines(keepends=True),
                                            fromfile=name, tofile=f"{name} (tuned)"))


def parse_mapping(items: Sequence[str]) -> dict[str, IniRef]:
    """``["pid.x.Pgain=[JOINT_0]P", ...]`` -> ``{pin: IniRef}``.

    Raises
    ------
    InputError
        For an entry that is not ``PIN=[SECTION]KEY``.
    """
    out: dict[str, IniRef] = {}
    for item in items:
        pin, sep, ref_text = item.partition("=")
        ref = parse_ref(ref_text)
        if not sep or ref is None or not pin.strip():
            raise InputError(f"--map {item!r}: write PIN=[SECTION]KEY, e.g. "
                             "pid.x.Pgain=[JOINT_0]P")
        out[pin.strip()] = IniRef(ref.section, ref.key, "--map")
    return out


def _pins(options: LinuxCNCOptions, gains: Mapping[str, Mapping[str, float]]
          ) -> list[tuple[str, str, float]]:
    """``(axis, pid pin, value)`` for every tuned gain, in campaign order."""
    out = []
    for axis, values in gains.items():
        ax = options.axes.get(axis)
        if ax is None:
            raise InputError(f"axis {axis} is not in [backend.axes]")
        for factor, value in values.items():
            param = ax.parameter(factor)
            if param is None:
                raise InputError(f"factor {factor} maps to no pid parameter of {ax.pid}")
            out.append((axis, f"{ax.pid}.{param}", float(value)))
    return out


def plan_ini_update(options: LinuxCNCOptions, base_dir: Path, ini: str | Path,
                    gains: Mapping[str, Mapping[str, float]],
                    mapping: Mapping[str, IniRef] | None = None,
                    hal_files: Sequence[str | Path] = ()) -> IniUpdate:
    """The INI with the final gains in their keys (nothing written yet).

    Parameters
    ----------
    options, base_dir
        The campaign's ``[backend]`` table and its folder.
    ini
        The INI to update.
    gains
        ``{axis: {factor: value}}``: the final gains.
    mapping
        ``{pin: IniRef}`` that overrides what the HAL's ``setp`` lines say.
    hal_files
        More HAL files whose ``setp`` lines map pins to keys.

    Raises
    ------
    InputError
        When a gain has no INI key, or its key is not in the INI (the first one, by name).
    """
    # The campaign's HAL files, then the INI's own [HAL] HALFILE files (LinuxCNC's start-up
    # loads those: their `setp ... [JOINT_0]P` lines say where the machine reads its gains).
    files = [*halfiles(read_ini(ini)), *hal_files]
    machine = MachineIni.load(options, base_dir, ini=Path(ini).resolve(), hal_files=files)
    assert machine.ini is not None
    mapping = dict(mapping or {})
    values: dict[tuple[str, str], str] = {}
    changes = []
    for axis, pin, value in _pins(options, gains):
        param = pin.rsplit(".", 1)[1]
        ref = mapping.get(pin) or machine.ref(axis, param)
        if ref is None:
            raise InputError(f"{pin} (axis {axis}) has no INI key: no `setp {pin} [JOINT_n]KEY` "
                             f"line in the HAL files and no backend.axes.{axis}.ini_keys; give "
                             f"one with --map {pin}=[JOINT_n]KEY")
        old = machine.ini.get(ref.section, ref.key)
        if old is None:
            raise InputError(f"{ref} (for {pin}) not found in {machine.ini.path}")
        values[(ref.section, ref.key)] = format_value(value)
        changes.append((pin, str(ref), old, format_value(value)))
    old_text = "".join(machine.ini.lines)
    return IniUpdate(Path(machine.ini.path), old_text, machine.ini.with_values(values),
                     tuple(changes))


def apply_ini_update(update: IniUpdate) -> Path | None:
    """Write the update (backup first, atomic replace); the backup's path, or ``None`` when
    nothing changes (the file is left alone)."""
    if update.new == update.old:
        return None
    return write_ini(update.path, update.new)


def hal_setp_lines(options: LinuxCNCOptions, gains: Mapping[str, Mapping[str, float]]) -> str:
    """``setp pid.x.Pgain 23.5`` lines of the final gains, for a HAL without an INI.

    Parameters
    ----------
    options
        The campaign's ``[backend]`` table (factor -> pid parameter).
    gains
        ``{axis: {factor: value}}``.
    """
    lines = [f"setp {pin} {format_value(value)}" for _, pin, value in _pins(options, gains)]
    return "\n".join(lines) + "\n"
