"""Controller laws of the twin, simulated exactly as the backends apply the gains (docs/twin.md §1).

Three laws, each a compiled step ``u = step(law, params, state, command, feedback, ts)`` over a
small state vector, shared by the closed-loop kernel (:mod:`taguchi_tune.twin._kernel`) and by
:func:`apply_law`, which replays a law open loop on logged command and feedback:

- ``"linuxcnc_pid"``: LinuxCNC's ``pid`` component (hal/components/pid.c, 2.9). The error is
  taken against the previous period's command when ``error_previous_target`` is 1 (pid.c's
  default), limited to ``maxerror``, then the dead band is removed (``e - deadband`` beyond it,
  0 within); the integrator ``errorI += e·T`` is frozen while the output sits in its limit
  with an error that would push it further (pid.c's anti-windup), then limited to
  ``maxerrorI``; ``errorD`` is the command's derivative minus the feedback's (pid.c computes
  both as differences over the period), limited to ``maxerrorD``; FF0..FF3 act on the command
  and its first three differences (each limited by ``maxcmdD``, ``maxcmdDD``, ``maxcmdDDD``);
  the output is limited to ``maxoutput``. Every limit of 0 means no limit, as in pid.c.
- ``"mmc"``: the paper's Samsung MMC / MEI position filter (docs/plant-model.md §1), the same
  arithmetic as the simulator's kernel: ``S = clamp(S + e, ±KL)``, ``u = (KP e + KI S +
  KD (e − e_prev) + KF (θc − θc_prev)) / 2^shift``, rounded and clamped to ±32767.
- ``"pidf"``: a documented PIDF for external programs: ``u = Kp e + I + D + Kff·dθc/dt``,
  ``I += Ki e T`` (frozen while the output is limited in the direction of e), ``D`` the
  backward-Euler ``Kd s / (Tf s + 1)`` of e, ``|u| <= umax`` (0: no limit).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from taguchi_tune.errors import InputError

__all__ = ["FEED_FORWARD", "LAWS", "Law", "apply_law", "law_step", "N_LAW_PARAMS", "N_LAW_STATE"]

#: Law name -> its parameters in packed order, with their defaults (pid.c's own for the pid).
LAWS: dict[str, dict[str, float]] = {
    "linuxcnc_pid": {
        "Pgain": 1.0, "Igain": 0.0, "Dgain": 0.0, "bias": 0.0, "FF0": 0.0, "FF1": 0.0,
        "FF2": 0.0, "FF3": 0.0, "deadband": 0.0, "maxerror": 0.0, "maxerrorI": 0.0,
        "maxerrorD": 0.0, "maxcmdD": 0.0, "maxcmdDD": 0.0, "maxcmdDDD": 0.0, "maxoutput": 0.0,
        "error_previous_target": 1.0,
    },
    "mmc": {"KP": 0.0, "KI": 0.0, "KL": 0.0, "KF": 0.0, "KD": 0.0, "shift": 5.0,
            "dac_max": 32767.0, "dac_round": 1.0},
    "pidf": {"Kp": 0.0, "Ki": 0.0, "Kd": 0.0, "Tf": 0.0, "Kff": 0.0, "umax": 0.0},
}
#: Per law, the parameters that act on the command alone (feed-forward): outside the feedback
#: loop, they cannot make it unstable, so the twin strategy lets them go further from the gains
#: the machine has held than the loop's gains (docs/twin.md §6).
FEED_FORWARD: dict[str, frozenset[str]] = {
    "linuxcnc_pid": frozenset({"FF0", "FF1", "FF2", "FF3"}), "mmc": frozenset({"KF"}),
    "pidf": frozenset({"Kff"})}

_CODES = {"linuxcnc_pid": 0, "mmc": 1, "pidf": 2}
N_LAW_PARAMS = max(len(p) for p in LAWS.values())
#: State: previous command, previous feedback, integrator, cmd_d, cmd_dd, cmd_ddd, limit
#: state, previous (filtered) error term.
N_LAW_STATE = 8


@dataclass(frozen=True)
class Law:
    """A controller law with every parameter given (gains and fixed settings).

    Parameters
    ----------
    name
        One of :data:`LAWS`.
    params
        Parameter name -> value; names missing take the law's defaults, unknown names are an
        :class:`InputError`.
    """

    name: str
    params: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.name not in LAWS:
            raise InputError(f"unknown controller law {self.name!r} (known: {', '.join(LAWS)})")
        unknown = sorted(set(self.params) - set(LAWS[self.name]))
        if unknown:
            raise InputError(f"law {self.name}: unknown parameter {unknown[0]!r} (known: "
                             f"{', '.join(LAWS[self.name])})")
        for key, value in self.params.items():
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise InputError(f"law {self.name}: parameter {key} must be a finite number")
        object.__setattr__(self, "params", {k: float(v) for k, v in self.params.items()})

    @property
    def code(self) -> int:
        """The kernel's integer code of the law."""
        return _CODES[self.name]

    def full(self) -> dict[str, float]:
        """Every parameter, defaults filled in."""
        return {**LAWS[self.name], **self.params}

    def with_params(self, **changes: float) -> Law:
        """The same law with some parameters replaced."""
        return Law(self.name, {**self.params, **changes})

    def pack(self) -> NDArray[np.float64]:
        """The kernel's parameter vector (length :data:`N_LAW_PARAMS`)."""
        out = np.zeros(N_LAW_PARAMS)
        values = list(self.full().values())
        out[: len(values)] = values
        return out


@numba.njit(cache=True, inline="always")
def _lim(x: float, m: float) -> float:
    """Clamp to ±m; m = 0 means no limit (pid.c's convention)."""
    if m != 0.0:
        if x > m:
            return m
        if x < -m:
            return -m
    return x


@numba.njit(cache=True, nogil=True)
def _pid(lp: np.ndarray, st: np.ndarray, cmd: float, fb: float, ts: float) -> float:
    rec = 1.0 / ts
    e = (st[0] if lp[16] != 0.0 else cmd) - fb
    e = _lim(e, lp[9])
    db = lp[8]
    if e > db:
        e -= db
    elif e < -db:
        e += db
    else:
        e = 0.0
    if e * st[6] <= 0.0:  # anti-windup: frozen while the output is limited in e's direction
        st[2] += e * ts
    st[2] = _lim(st[2], lp[10])
    cmd_v = (cmd - st[0]) * rec
    error_d = _lim(cmd_v - (fb - st[1]) * rec, lp[11])
    old_d, old_dd = st[3], st[4]
    st[3] = _lim(cmd_v, lp[12])
    st[4] = _lim((st[3] - old_d) * rec, lp[13])
    st[5] = _lim((st[4] - old_dd) * rec, lp[14])
    st[0] = cmd
    st[1] = fb
    u = (lp[3] + lp[0] * e + lp[1] * st[2] + lp[2] * error_d + cmd * lp[4] + st[3] * lp[5]
         + st[4] * lp[6] + st[5] * lp[7])
    m = lp[15]
    if m != 0.0:
        if u > m:
            u = m
            st[6] = 1.0
        elif u < -m:
            u = -m
            st[6] = -1.0
        else:
            st[6] = 0.0
    return u


@numba.njit(cache=True, nogil=True)
def _mmc(lp: np.ndarray, st: np.ndarray, cmd: float, fb: float, ts: float) -> float:
    e = cmd - fb
    kl = lp[2]
    st[2] = min(max(st[2] + e, -kl), kl)
    scale = 2.0 ** lp[5]
    u = (lp[0] * e + lp[1] * st[2] + lp[4] * (e - st[7])) / scale + lp[3] * (cmd - st[0]) / scale
    if lp[7] > 0.0:
        dm = lp[6]
        u = min(max(math.floor(u + 0.5), -dm), dm)
    st[7] = e
    st[0] = cmd
    st[1] = fb
    return u


@numba.njit(cache=True, nogil=True)
def _pidf(lp: np.ndarray, st: np.ndarray, cmd: float, fb: float, ts: float) -> float:
    e = cmd - fb
    e_prev = st[1]  # the previous error (pidf keeps e, not the feedback, in slot 1)
    if e * st[6] <= 0.0:
        st[2] += lp[1] * e * ts
    st[5] = (lp[3] * st[5] + lp[2] * (e - e_prev)) / (lp[3] + ts)
    u = lp[0] * e + st[2] + st[5] + lp[4] * (cmd - st[0]) / ts
    m = lp[5]
    st[6] = 0.0
    if m != 0.0:
        if u > m:
            u = m
            st[6] = 1.0
        elif u < -m:
            u = -m
            st[6] = -1.0
    st[0] = cmd
    st[1] = e
    return u


@numba.njit(cache=True, nogil=True)
def law_step(code: int, lp: np.ndarray, st: np.ndarray, cmd: float, fb: float,
             ts: float) -> float:
    """One period of law ``code`` (0 pid, 1 mmc, 2 pidf): the output; ``st`` is updated."""
    if code == 0:
        return _pid(lp, st, cmd, fb, ts)
    if code == 1:
        return _mmc(lp, st, cmd, fb, ts)
    return _pidf(lp, st, cmd, fb, ts)


@numba.njit(cache=True, nogil=True)
def law_reset(code: int, st: np.ndarray, cmd: float, fb: float) -> None:
    """Initial state of an axis at rest at ``fb`` holding ``cmd`` (integrator empty)."""
    st[:] = 0.0
    st[0] = cmd
    st[1] = cmd - fb if code == 2 else fb
    st[7] = cmd - fb


@numba.njit(cache=True, nogil=True)
def _replay(code: int, lp: np.ndarray, st: np.ndarray, cmd: np.ndarray, fb: np.ndarray,
            ts: float, out: np.ndarray) -> None:
    for k in range(cmd.shape[0]):
        out[k] = law_step(code, lp, st, cmd[k], fb[k], ts)


def apply_law(law: Law, command: ArrayLike, feedback: ArrayLike, ts_s: float, *,
              state: ArrayLike | None = None) -> NDArray[np.float64]:
    """Replay a law open loop: its output for every period of logged command and feedback.

    Parameters
    ----------
    law
        The law and its parameters.
    command, feedback
        What the law reads each period (same length); ``feedback[k]`` is the value the law
        saw in period ``k``.
    ts_s
        Period, s.
    state
        Initial state (:data:`N_LAW_STATE` values); default: all zero, which is pid.c's state
        after ``loadrt`` (previous command and feedback 0).
    """
    c = np.ascontiguousarray(command, dtype=np.float64)
    f = np.ascontiguousarray(feedback, dtype=np.float64)
    if c.shape != f.shape or c.ndim != 1:
        raise InputError("command and feedback must be 1-D arrays of one length")
    if not ts_s > 0:
        raise InputError(f"the period must be positive, got {ts_s!r}")
    st = np.zeros(N_LAW_STATE) if state is None else np.array(state, dtype=np.float64)
    out = np.empty_like(c)
    _replay(law.code, law.pack(), st, c, f, float(ts_s), out)
    return out
