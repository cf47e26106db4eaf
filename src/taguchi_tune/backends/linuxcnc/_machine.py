"""What a campaign's INI says about each axis: where its gains live and its limits.

:class:`MachineIni` joins the INI (``[backend] ini``) with the HAL lines that read it: for
each campaign axis, which INI key holds each pid parameter (from ``setp pid.x.Pgain
[JOINT_0]P`` in the HAL files, or the axis's ``ini_keys``), the joint's section, its
following-error limits, speed and acceleration limits and travel (docs/linuxcnc.md).

The HAL files searched for ``setp`` lines are own mode's ``hal_files``; in attach mode (the
backend loads nothing) the INI's own ``[HAL] HALFILE`` entries, as LinuxCNC loads them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from taguchi_tune.backends.linuxcnc._ini import (
    IniFile,
    IniRef,
    hal_numbers,
    hal_references,
    halfiles,
    parse_ref,
    read_ini,
)
from taguchi_tune.backends.linuxcnc._options import LinuxCNCOptions
from taguchi_tune.errors import InputError

__all__ = ["MachineIni", "check_motion", "ferror_limit", "initial_gains"]


def ferror_limit(ferror: float, min_ferror: float | None, speed: float,
                 max_velocity: float | None) -> float:
    """LinuxCNC's following-error limit at ``speed`` (motion's control.c).

    The limit grows with the commanded speed, ``FERROR * |v| / MAX_VELOCITY``, and never drops
    below ``MIN_FERROR``. An experiment gets one limit: the one at its peak commanded speed,
    the largest LinuxCNC would allow during the move (without ``MAX_VELOCITY``: ``FERROR``).
    """
    limit = ferror if not max_velocity else ferror * min(1.0, abs(speed) / max_velocity)
    return max(limit, min_ferror or 0.0)


@dataclass
class MachineIni:
    """The INI of a LinuxCNC campaign and the HAL ``setp`` lines that read it.

    Parameters
    ----------
    options
        The ``[backend]`` table.
    ini
        The INI (``None``: the campaign names none).
    refs
        ``{pin: IniRef}`` from the HAL files' ``setp NAME [SECTION]KEY`` lines.
    numbers
        ``{pin: value}`` from their numeric ``setp`` lines.
    """

    options: LinuxCNCOptions
    ini: IniFile | None
    refs: dict[str, IniRef] = field(default_factory=dict)
    numbers: dict[str, float] = field(default_factory=dict)

    @classmethod
    def load(cls, options: LinuxCNCOptions, base_dir: Path, ini: str | Path | None = None,
             hal_files: Sequence[str | Path] = ()) -> MachineIni:
        """Read the INI (``ini``, else the option) and the HAL files that reference it.

        Parameters
        ----------
        options, base_dir
            The table and the folder its relative paths are resolved against.
        ini
            Another INI than the campaign's (``apply --ini``).
        hal_files
            More HAL files to read ``setp`` lines from.
        """
        name = ini if ini is not None else options.ini
        ini_file = read_ini(Path(base_dir) / name) if name is not None else None
        files = [Path(base_dir) / f for f in options.hal_files]
        if ini_file is not None and options.mode == "attach":
            files += halfiles(ini_file)
        files += [Path(f) for f in hal_files]
        for f in files:
            if not f.is_file():
                raise InputError(f"HAL file {f} not found")
        return cls(options, ini_file, hal_references(files), hal_numbers(files))

    # --- where the gains live ----------------------------------------------------------------
    def ref(self, axis: str, param: str) -> IniRef | None:
        """The INI key of ``axis``'s pid parameter ``param`` (``ini_keys`` first).

        Parameters
        ----------
        axis
            The campaign's axis.
        param
            The pid component's parameter (a factor's name, ``Pgain``).
        """
        ax = self.options.axes[axis]
        if param in ax.ini_keys:
            ref = parse_ref(ax.ini_keys[param])
            assert ref is not None  # validated with the options
            return IniRef(ref.section, ref.key, f"backend.axes.{axis}.ini_keys")
        return self.refs.get(f"{ax.pid}.{param}")

    def section(self, axis: str) -> str | None:
        """The joint's section: ``ini_section``, else the one its gains are read from."""
        ax = self.options.axes[axis]
        if ax.ini_section:
            return ax.ini_section
        prefix = f"{ax.pid}."
        sections = [r.section for name, r in self.refs.items() if name.startswith(prefix)]
        sections += [ref.section for r in ax.ini_keys.values() if (ref := parse_ref(r))]
        return sections[0] if sections else None

    def number(self, axis: str, key: str) -> tuple[float, str] | None:
        """``(value, "[JOINT_0]KEY in mill.ini")`` of the joint's ``key``, or ``None``.

        Parameters
        ----------
        axis, key
            The campaign axis (its joint's section) and the INI key.
        """
        section = self.section(axis)
        if self.ini is None or section is None:
            return None
        value = self.ini.number(section, key)
        return None if value is None else (value, f"[{section}]{key} in {self.ini.path}")

    def initial(self, axis: str, params: dict[str, str]) -> dict[str, float]:
        """Starting gains ``{factor: value}`` as the HAL sets them from the INI.

        Parameters
        ----------
        axis
            The campaign axis.
        params
            ``{factor: pid parameter}`` of the campaign's factors.

        Raises
        ------
        InputError
            When a parameter has no INI key and no numeric ``setp`` either, or its key is
            missing from the INI.
        """
        if self.ini is None:
            raise InputError(f"axes.{axis}.initial = \"ini\" needs [backend] ini = \"...\"")
        pid = self.options.axes[axis].pid
        out: dict[str, float] = {}
        for factor, param in params.items():
            ref = self.ref(axis, param)
            if ref is not None:
                value = self.ini.number(ref.section, ref.key)
                if value is None:
                    raise InputError(f"{ref} (read by {ref.where}) not found in {self.ini.path}")
                out[factor] = value
            elif f"{pid}.{param}" in self.numbers:
                out[factor] = self.numbers[f"{pid}.{param}"]
            else:
                raise InputError(f"axes.{axis}.initial = \"ini\": no HAL line sets {pid}.{param} "
                                 f"(factor {factor}) from the INI; add `setp {pid}.{param} "
                                 f"[JOINT_n]KEY` to the HAL or backend.axes.{axis}.ini_keys")
        return out

    # --- the joint's limits ------------------------------------------------------------------
    def limit_at(self, axis: str, speed: float) -> tuple[float, str] | None:
        """The following-error limit of ``axis`` at ``speed`` from ``FERROR`` / ``MIN_FERROR``.

        Parameters
        ----------
        axis
            The campaign's axis.
        speed
            The commanded speed, position units/s.
        """
        ferror = self.number(axis, "FERROR")
        if ferror is None:
            return None
        low = self.number(axis, "MIN_FERROR")
        vmax = self.number(axis, "MAX_VELOCITY")
        limit = ferror_limit(ferror[0], low[0] if low else None, speed,
                             vmax[0] if vmax else None)
        return limit, ferror[1]

    def travel(self, axis: str) -> tuple[float, float, str] | None:
        """``(min, max, where)`` no move may leave: ``travel``, else ``MIN_LIMIT`` /
        ``MAX_LIMIT``."""
        ax = self.options.axes[axis]
        if ax.travel is not None:
            return ax.travel[0], ax.travel[1], f"backend.axes.{axis}.travel"
        low, high = self.number(axis, "MIN_LIMIT"), self.number(axis, "MAX_LIMIT")
        if low is None or high is None:
            return None
        return low[0], high[0], f"{low[1]} / MAX_LIMIT"


def initial_gains(options: LinuxCNCOptions, base_dir: Path, axis: str,
                  factors: Sequence[str]) -> dict[str, float]:
    """Registry hook for ``[axes.X] initial = "ini"``: ``axis``'s gains as its HAL sets them.

    Parameters
    ----------
    options, base_dir
        The ``[backend]`` table and the folder its paths are relative to.
    axis
        The campaign axis.
    factors
        The campaign's factor names.

    Raises
    ------
    InputError
        For an axis not in ``[backend.axes]``, a factor that maps to no pid parameter, or a
        gain the INI does not hold.
    """
    if axis not in options.axes:
        raise InputError(f"axis {axis} is not mapped to a pid instance in [backend.axes]")
    ax = options.axes[axis]
    params: dict[str, str] = {}
    for factor in factors:
        param = ax.parameter(factor)
        if param is None:
            raise InputError(f"factor {factor} maps to no pid parameter of {ax.pid}")
        params[factor] = param
    return MachineIni.load(options, base_dir).initial(axis, params)


def check_motion(machine: MachineIni, axis: str, speed: float, acceleration: float,
                 low: float, high: float, where: str) -> None:
    """Refuse a move the machine's INI or the campaign's travel does not allow.

    Parameters
    ----------
    machine
        The campaign's INI view.
    axis
        The campaign axis.
    speed, acceleration
        The move's peak commanded speed (position units/s) and acceleration (units/s^2).
    low, high
        The lowest and highest absolute position the move commands.
    where
        The experiment, for the message.

    Raises
    ------
    InputError
        Naming the INI file and key (or the campaign key) that the move would exceed.
    """
    unit = machine.options.position_unit
    vmax = machine.number(axis, "MAX_VELOCITY")
    if vmax is not None and speed > vmax[0] * (1 + 1e-9):
        raise InputError(f"{where}: axis {axis} would move at {speed:g} {unit}/s, above "
                         f"{vmax[1]} = {vmax[0]:g}")
    amax = machine.number(axis, "MAX_ACCELERATION")
    if amax is not None and acceleration > amax[0] * (1 + 1e-9):
        raise InputError(f"{where}: axis {axis}: [backend] acceleration = {acceleration:g} "
                         f"{unit}/s^2 is above {amax[1]} = {amax[0]:g}")
    travel = machine.travel(axis)
    if travel is not None and (low < travel[0] or high > travel[1]):
        raise InputError(f"{where}: axis {axis} would move over [{low:g}, {high:g}] {unit}, "
                         f"outside its travel [{travel[0]:g}, {travel[1]:g}] ({travel[2]}); "
                         "shorten the stroke or move the axis first")
