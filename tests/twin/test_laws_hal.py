"""The twin's pid law against LinuxCNC's real ``pid`` component (docs/twin.md §1).

One HAL session drives several ``pid`` instances, each with its own parameters, from one
recorded command/feedback stream (``streamer``) and logs their outputs (``sampler``); the law
replayed on the same stream must give the same outputs to halsampler's six decimals.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from taguchi_tune.backends.linuxcnc._rtapi import drop_fifo_folder, rtapi_env
from taguchi_tune.twin.laws import Law, apply_law

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "backends" / "linuxcnc"))
from hal_helpers import no_hal_left  # noqa: E402

__all__ = ["no_hal_left"]

#: Each set exercises a part of pid.c: limits of 0 (none), the integrator limit and its
#: anti-windup at maxoutput, the dead band, maxerror, Dgain, FF0..FF3, bias, the error against
#: the current command (error-previous-target off).
CASES: list[dict[str, float]] = [
    {"Pgain": 30.0, "Igain": 50.0, "FF1": 0.9, "FF2": 0.01},
    {"Pgain": 80.0, "Igain": 400.0, "maxerrorI": 0.002, "maxoutput": 3.0, "FF1": 1.0},
    {"Pgain": 20.0, "Igain": 10.0, "deadband": 0.02, "maxerror": 0.05, "bias": 0.3},
    {"Pgain": 5.0, "Dgain": 0.02, "FF0": 0.5, "FF3": 1e-5, "maxerrorD": 5.0, "maxcmdD": 3.0,
     "maxcmdDD": 400.0},
    {"Pgain": 40.0, "Igain": 100.0, "FF1": 1.0, "maxoutput": 0.0, "maxerrorI": 0.0,
     "error_previous_target": 0.0},
]
N = 600


def _stream(seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A command with moves, reversals and steps, a feedback that lags it with noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * 1e-3
    cmd = 2.0 * np.sin(2 * np.pi * 1.5 * t) + np.where(t > 0.35, 0.5, 0.0)
    fb = np.concatenate([[0.0], cmd[:-1]]) * 0.98 + rng.normal(0.0, 0.01, N)
    return cmd, fb


def _run_hal(folder: Path, cmd: np.ndarray, fb: np.ndarray) -> np.ndarray:
    names = [f"pid.t{i}" for i in range(len(CASES))]
    rows = "\n".join(f"{i} {c:.17g} {f:.17g}" for i, (c, f) in enumerate(zip(cmd, fb, strict=True)))
    (folder / "in.txt").write_text(rows + "\n")
    lines = ["loadrt threads name1=t period1=1000000",
             f"loadrt pid names={','.join(names)}",
             f"loadrt streamer depth={N + 8} cfg=fff",
             f"loadrt sampler depth={N + 8} cfg=f{'f' * len(names)}",
             "addf streamer.0 t"]
    lines += [f"addf {n}.do-pid-calcs t" for n in names]
    lines += ["addf sampler.0 t", "net i streamer.0.pin.0 => sampler.0.pin.0",
              "net c streamer.0.pin.1 => " + " ".join(f"{n}.command" for n in names),
              "net f streamer.0.pin.2 => " + " ".join(f"{n}.feedback" for n in names)]
    for j, (n, case) in enumerate(zip(names, CASES, strict=True)):
        lines.append(f"net o{j} {n}.output => sampler.0.pin.{j + 1}")
        for key, value in case.items():
            pin = "error-previous-target" if key == "error_previous_target" else key
            lines.append(f"setp {n}.{pin} {value:.17g}" if pin != "error-previous-target"
                         else f"setp {n}.{pin} {int(value)}")
        lines.append(f"setp {n}.enable 1")
    lines += [f"loadusr -w halstreamer {folder / 'in.txt'}", "start",
              f"loadusr -w halsampler -n {N} {folder / 'out.txt'}", "stop"]
    (folder / "t.hal").write_text("\n".join(lines) + "\n")
    env = rtapi_env(folder)
    try:
        done = subprocess.run(["halrun", "-f", str(folder / "t.hal")], env=env, timeout=120,
                              capture_output=True, text=True, stdin=subprocess.DEVNULL)
    finally:
        subprocess.run(["halrun", "-U"], env=env, capture_output=True, check=False)
        drop_fifo_folder(env)
    assert done.returncode == 0, done.stderr[-2000:]
    return np.loadtxt(folder / "out.txt")


def test_pid_law_matches_the_real_hal_pid(tmp_path: Path) -> None:
    cmd, fb = _stream()
    logged = _run_hal(tmp_path, cmd, fb)
    index = logged[:, 0].astype(int)
    assert index[0] == 0 and np.all(np.diff(index) == 1)  # one row per period, from the first
    for j, case in enumerate(CASES):
        mine = apply_law(Law("linuxcnc_pid", case), cmd, fb, 1e-3)[index]
        hal = logged[:, j + 1]
        scale = max(1.0, float(np.max(np.abs(hal))))
        # halsampler prints %f: 6 decimals, so 5e-7 absolute is its rounding.
        assert np.max(np.abs(mine - hal)) <= 5.1e-7 + 1e-12 * scale, (case, np.max(
            np.abs(mine - hal)))
        assert np.ptp(hal) > 0.1  # each case moves its output (no vacuous match at 0)

