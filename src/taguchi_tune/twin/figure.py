"""The twin's figure: measured against twin following error on held-out moves (docs/twin.md)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from taguchi_tune.twin.traces import AxisTraces
from taguchi_tune.twin.twin import Twin

__all__ = ["twin_figure", "held_out_overlays"]


def held_out_overlays(twin: Twin, traces: AxisTraces,
                      per_level: int = 1) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """``(label, t, measured error, twin error)`` for the first held-out moves of each noise
    level, the twin run on the move's own logged command, gains and integrator start."""
    from taguchi_tune.twin.fit import _errors, _resolve_law, _strokes

    held = {m.key for m in twin.quality.held_out}
    _, _, _, integ0 = _resolve_law(traces)
    chosen: list[int] = []
    count: dict[tuple[tuple[str, float], ...], int] = {}
    for i, m in enumerate(traces.moves):
        key = tuple(sorted(m.noise.items()))
        if m.key in held and count.get(key, 0) < per_level:
            count[key] = count.get(key, 0) + 1
            chosen.append(i)
    moves = [traces.moves[i] for i in chosen]
    if not moves:
        return []
    errs = _errors(twin.law, traces, twin.model, moves, _strokes(traces, moves), twin.align,
                   twin.n_sub, [integ0[i] for i in chosen])
    nrmse = {m.key: m.nrmse for m in twin.quality.moves}
    out = []
    for m, e in zip(moves, errs, strict=True):
        noise = ", ".join(f"{k} {v:g}" for k, v in m.noise.items())
        gains = ", ".join(f"{k} {v:g}" for k, v in m.gains.items())
        out.append((f"{m.key} ({noise}; {gains}): NRMSE {nrmse[m.key]:.1%}",
                    np.arange(m.command.size) * traces.ts_s, m.command - m.feedback, e))
    return out


def twin_figure(twin: Twin, traces: AxisTraces, path: str | os.PathLike[str]) -> None:
    """Write the overlay figure (PNG or SVG by suffix); the caller checked the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from taguchi_tune.io.output import save_figure

    overlays = held_out_overlays(twin, traces)
    fig: Any
    fig, axes = plt.subplots(max(len(overlays), 1), 1, figsize=(9, 2.4 * max(len(overlays), 1)),
                             squeeze=False)
    for ax, (label, t, measured, model) in zip(axes[:, 0], overlays, strict=False):
        ax.plot(t, measured, lw=1.2, label="measured")
        ax.plot(t, model, lw=1.0, ls="--", label="twin")
        ax.set_title(label, fontsize=8)
        ax.set_ylabel(f"following error\n({twin.position_unit})", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)", fontsize=8)
    fig.suptitle(f"Twin of {twin.axis} ({twin.law.name} law, {twin.model.mode} model): "
                 f"held-out moves; {twin.quality.reason}", fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
