"""``taguchi-tune simulate --machine eclipse``: the machine's side of the simulate command.

:func:`simulate_cli` is called by ``cli/simulate.py`` with its parsed arguments. It reads the
per-axis gains (a TOML file of ``[M1] KP=.. KI=.. KL=.. KF=..`` tables; axes not in the file, or
no file, run their group's Table 1 gains), runs the machining path at each feedrate in one
kernel call, and prints a table or the JSON document of docs/eclipse-model.md with the per-axis
S/N over the feedrates (smaller-the-better, the paper's eq. 2) and the contour errors.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from taguchi_tune.paper import FEEDRATE_M_PER_MIN

__all__ = ["simulate_cli", "load_machine_gains"]

DEFAULT_FEEDRATES = FEEDRATE_M_PER_MIN  # the paper's (Section 5)


class _AxisGains(BaseModel):
    model_config = ConfigDict(extra="forbid")
    KP: float
    KI: float
    KL: float = Field(ge=0)
    KF: float
    KD: float = 0.0


class _GainsFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    M1: _AxisGains | None = None
    M2: _AxisGains | None = None
    M3: _AxisGains | None = None
    M4: _AxisGains | None = None
    M5: _AxisGains | None = None
    M6: _AxisGains | None = None
    M7: _AxisGains | None = None
    M8: _AxisGains | None = None


def load_machine_gains(path: str | None) -> dict[str, Any]:
    """Per-axis :class:`~taguchi_tune.control.Gains` from a TOML file (Table 1 where absent)."""
    from taguchi_tune.control import Gains
    from taguchi_tune.io.tomlfile import load_toml, validate_model
    from taguchi_tune.plant.eclipse._machine import table1_gains

    gains = table1_gains()
    if path is None:
        return dict(gains)
    parsed = validate_model(_GainsFile, load_toml(path))
    for axis in gains:
        table = getattr(parsed, axis)
        if table is not None:
            gains[axis] = Gains(kp=table.KP, ki=table.KI, kl=table.KL, kf=table.KF, kd=table.KD)
    return dict(gains)


def _plot(results: list[Any], filename: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from taguchi_tune.plant.eclipse._geometry import ACTUATED_AXES

    fig = plt.figure(figsize=(12, 8))
    path = results[0].request.path or None
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    from taguchi_tune.plant.eclipse._model import MachineModel

    jp = path or MachineModel().path(results[0].request.feedrate_m_per_min)
    tilt = np.degrees(jp.poses[:, 3])
    ax3.scatter(jp.poses[::20, 0], jp.poses[::20, 1], jp.poses[::20, 2], c=tilt[::20], s=2,
                cmap="viridis")
    ax3.set_xlabel("x mm")
    ax3.set_ylabel("y mm")
    ax3.set_zlabel("z mm")
    ax3.set_title("spindle-nose path (colour: tilt deg)")
    ax_t = fig.add_subplot(2, 2, 2)
    ax_t.plot(jp.time_s, tilt)
    ax_t.set_xlabel("time s")
    ax_t.set_ylabel("tilt deg")
    ax_t.set_title(f"tilt at {jp.feedrate_m_per_min:g} m/min")
    ax_e = fig.add_subplot(2, 2, 3)
    worst = max(results, key=lambda r: r.request.feedrate_m_per_min)
    for i, axis in enumerate(ACTUATED_AXES):
        ax_e.plot(worst.time_s, worst.command_counts[i] - worst.actual_counts[i], label=axis)
    ax_e.set_xlabel("time s")
    ax_e.set_ylabel("following error counts")
    ax_e.set_title(f"per-axis error at {worst.request.feedrate_m_per_min:g} m/min")
    ax_e.legend(ncol=4, fontsize=7)
    ax_c = fig.add_subplot(2, 2, 4)
    for r in results:
        ax_c.plot(r.time_s, r.contour_error_mm, label=f"{r.request.feedrate_m_per_min:g} m/min")
    ax_c.set_xlabel("time s")
    ax_c.set_ylabel("contour error mm")
    ax_c.legend()
    fig.tight_layout()
    from taguchi_tune.io.output import save_figure

    save_figure(fig, filename)


def simulate_cli(args: argparse.Namespace) -> int:
    """Run the Eclipse on its machining path for ``taguchi-tune simulate --machine eclipse``.

    Reads ``args.gains_file`` (TOML or None), ``args.feedrate`` (m/min list or None for
    0.6 1.2 2.4), ``args.json``, ``args.csv`` (logged traces of every run), ``args.plot``
    (the path with the tilt and the per-axis errors) and, if present, ``args.seed``,
    ``args.disconnected`` and ``args.path_file`` (a CSV of waypoints instead of the built-in
    machining path). Returns the exit code (0).
    """
    from taguchi_tune.control import sn_smaller
    from taguchi_tune.errors import InputError
    from taguchi_tune.plant.eclipse._geometry import ACTUATED_AXES
    from taguchi_tune.plant.eclipse._machine import MachineRequest, simulate_machine

    gains = load_machine_gains(getattr(args, "gains_file", None))
    feedrates = getattr(args, "feedrate", None) or DEFAULT_FEEDRATES
    for f in feedrates:
        if not float(f) > 0:
            raise InputError(f"feedrate must be a positive m/min value, got {f}", "--feedrate")
    seed = int(getattr(args, "seed", 0) or 0)
    connected = not bool(getattr(args, "disconnected", False))
    path_file = getattr(args, "path_file", None)
    paths: list[Any] = [None] * len(feedrates)
    if path_file:
        from taguchi_tune.plant.eclipse._pathfile import path_from_csv

        paths = [path_from_csv(path_file, float(f)) for f in feedrates]
    requests = [MachineRequest(gains, float(f), connected=connected, seed=seed + i, path=p)
                for i, (f, p) in enumerate(zip(feedrates, paths, strict=True))]
    results = simulate_machine(requests)

    rows = [row for r in results for row in r.summary()]
    sn = {}
    for axis in ACTUATED_AXES:
        sn[axis] = sn_smaller([r.y[axis] for r in results])
    contour = {
        f"{r.request.feedrate_m_per_min:g}": {
            "max": r.max_contour_error_mm, "rms": r.rms_contour_error_mm,
            "status": "ok" if r.ok else "tripped", "trip_reason": r.trip_reason,
            "trip_axis": r.trip_axis,
        }
        for r in results
    }
    if getattr(args, "csv", None):
        import pandas as pd

        frames = []
        for r in results:
            frame = r.to_pandas()
            frame.insert(0, "feedrate_m_per_min", r.request.feedrate_m_per_min)
            frames.append(frame)
        from taguchi_tune.io.output import atomic_output

        with atomic_output(args.csv) as handle:
            pd.concat(frames).to_csv(handle, index=False, lineterminator="\n")
    if getattr(args, "plot", None):
        _plot(results, args.plot)
    if getattr(args, "json", False):
        from taguchi_tune.cli._output import print_json

        print_json({"machine": "eclipse", "results": rows, "sn": sn,
                    "contour_error_mm": contour})
        return 0
    out = sys.stdout
    out.write(f"Eclipse, {'connected' if connected else 'disconnected'}, "
              f"feedrates {', '.join(f'{f:g}' for f in feedrates)} m/min\n")
    out.write(f"{'axis':<5}{'feed':>6}{'status':>9}{'y':>12}{'max e':>10}{'rms e':>10}\n")
    for row in rows:
        out.write(f"{row['axis']:<5}{row['feedrate']:>6g}{row['status']:>9}{row['y']:>12.5f}"
                  f"{row['max_following_error']:>10.0f}{row['rms_following_error']:>10.1f}\n")
    out.write("S/N dB: " + ", ".join(f"{a} {v:.2f}" for a, v in sn.items()) + "\n")
    for key, c in contour.items():
        out.write(f"contour error at {key} m/min: max {c['max']:.4f} mm, rms {c['rms']:.4f} mm"
                  + (f" (tripped: {c['trip_axis']} {c['trip_reason']})" if c['trip_reason']
                     else "") + "\n")
    return 0
