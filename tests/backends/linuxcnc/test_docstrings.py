"""Every public callable of the LinuxCNC backend is documented, its parameters in the Parameters
section (parsed by numpydoc, ``tests/docstrings.py``)."""

from __future__ import annotations

import inspect

import pytest
from docstrings import check_documented

import taguchi_tune.backends.linuxcnc as linuxcnc
from taguchi_tune.backends.linuxcnc import (
    _apply,
    _check_hal,
    _ini,
    _machine,
    _motion,
    _outcome,
    _recovery,
    _rest,
    _session,
    _wiring,
)


def _cases() -> list[tuple[str, object, str]]:
    objects = [getattr(linuxcnc, n) for n in linuxcnc.__all__ if not n.isupper()]
    objects += [_session.HalSession, _session.AgentProcess, _recovery.HalLock,
                _recovery.Journal, _motion.plan_motion, _motion.axis_metrics,
                _wiring.own_additions, _wiring.discover, _wiring.check_axes,
                _motion.plan_return, _rest.settle, _outcome.measure, _check_hal.check_hal,
                _machine.MachineIni, _machine.check_motion, _machine.initial_gains,
                _ini.IniFile, _ini.write_ini, _ini.hal_references, _apply.plan_ini_update,
                _apply.apply_ini_update, _apply.hal_setp_lines]
    out = []
    for obj in objects:
        if inspect.isclass(obj):
            if "__init__" in vars(obj):
                out.append((f"{obj.__name__}.__init__", obj.__init__, obj.__doc__ or ""))
            for name, member in vars(obj).items():
                if not name.startswith("_") and inspect.isfunction(member):
                    out.append((f"{obj.__name__}.{name}", member, member.__doc__ or ""))
        else:
            out.append((obj.__name__, obj, obj.__doc__ or ""))  # type: ignore[attr-defined]
    return out


CASES = _cases()


@pytest.mark.parametrize(("name", "func", "doc"), CASES, ids=[c[0] for c in CASES])
def test_documented(name: str, func: object, doc: str) -> None:
    check_documented(name, func, doc)
