"""``taguchi-tune simulate``: run the built-in simulator at one set of gains (docs/design.md §5).

``--machine axis`` (default) runs one axis of a motor class a full stroke up and down at each
feedrate (the paper's Design of Experiment I path) and reports y per feedrate and the
smaller-the-better S/N over them; ``--machine eclipse`` runs the connected machine on its
machining path (:mod:`taguchi_tune.cli._simulate_machine`).
"""

from __future__ import annotations

import argparse
from typing import Any

from taguchi_tune.errors import InputError
from taguchi_tune.paper import FEEDRATE_PULSE_50MS

__all__ = ["register"]

DEFAULT_FEEDRATES = FEEDRATE_PULSE_50MS  # the paper's (Table 2), as the simulator backend's


def register(subparsers: Any) -> None:
    """Add the ``simulate`` command."""
    parser = subparsers.add_parser(
        "simulate", help="simulate an axis (or the Eclipse machine) at given gains",
        description="Simulate the built-in servo axis a full stroke up and down at each "
                    "feedrate (pulse/50 ms) and report the paper's index y and S/N.")
    parser.add_argument("--machine", choices=("axis", "eclipse"), default="axis")
    parser.add_argument("--motor", default="CSMG-04",
                        help="motor class: CSMG-06, CSMG-04 (default) or CSMG-02")
    parser.add_argument("--gains", help="KP=..,KI=..,KL=..,KF=..[,KD=..] (default: the motor "
                                        "class's Table 1 gains; missing names from Table 1)")
    parser.add_argument("--gains-file", dest="gains_file",
                        help="per-axis gains TOML (--machine eclipse)")
    parser.add_argument("--feedrate", type=float, nargs="+",
                        help="feedrates, pulse/50 ms for the axis (default 1350 4000 6800)")
    parser.add_argument("--profile", choices=("trapezoid", "scurve"), default="trapezoid")
    parser.add_argument("--seed", type=int, default=0, help="noise seed")
    parser.add_argument("--disconnected", action="store_true",
                        help="eclipse: fixed rod disconnected (axes independent)")
    parser.add_argument("--path", dest="path_file",
                        help="eclipse: a CSV of spindle-nose waypoints (columns x, y, z in "
                        "mm, tilt[, side, spin] in degrees) instead of the representative "
                        "machining path")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--csv", help="write the per-sample traces to this CSV file")
    parser.add_argument("--plot", help="write position and velocity errors (Fig. 6) to a file "
                        "(.png, .svg or .pdf)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --csv / --plot file of another kind")
    parser.set_defaults(handler=_run)


def _check_outputs(args: argparse.Namespace) -> None:
    # Before simulating: a refused output costs nothing and writes nothing.
    from taguchi_tune.doe.plots import check_plot_path
    from taguchi_tune.io.output import check_output, guard_output, kind_of_suffix

    inputs = [f for f in (args.gains_file, args.path_file) if f]
    if args.csv:
        guard_output(args.csv, (".csv",), inputs=inputs, force=args.force)
    if args.plot:
        check_output(check_plot_path(args.plot), kind_of_suffix(args.plot, "png"),
                     inputs=inputs, force=args.force)
    if args.csv and args.plot and args.csv == args.plot:
        raise InputError("--csv and --plot name the same file", args.csv)


def _run(args: argparse.Namespace) -> int:
    _check_outputs(args)
    if args.machine == "eclipse":
        from taguchi_tune.cli._simulate_machine import simulate_cli

        return int(simulate_cli(args))
    return _run_axis(args)


def _run_axis(args: argparse.Namespace) -> int:
    from taguchi_tune.cli._output import print_json
    from taguchi_tune.control import Gains, parse_gains, sn_smaller
    from taguchi_tune.plant import DEFAULT_AXIS, MOTOR_NAMES, TABLE1_GAINS, AxisRequest, simulate

    if args.motor not in MOTOR_NAMES:
        raise InputError(f"unknown motor {args.motor!r} (known: {', '.join(MOTOR_NAMES)})")
    default = Gains(*TABLE1_GAINS[args.motor])
    gains = parse_gains(args.gains, default) if args.gains is not None else default
    feeds = list(args.feedrate) if args.feedrate else list(DEFAULT_FEEDRATES)
    for f in feeds:
        if not f > 0:
            raise InputError(f"--feedrate must be positive, got {f:g}")
    axis = DEFAULT_AXIS[args.motor]
    results = simulate([AxisRequest(motor=args.motor, gains=gains, feedrate=f,
                                    profile=args.profile, axis=axis, seed=args.seed)
                        for f in feeds])
    sn = sn_smaller([r.y for r in results])
    if args.csv:
        _write_csv(results, args.csv)
    if args.plot:
        _plot(results, args.plot)
    if args.json:
        print_json({
            "machine": "axis",
            "motor": args.motor,
            "gains": gains.as_dict(),
            "results": [{
                "axis": axis, "feedrate": _number(r.request.feedrate), "status": r.status,
                "y": r.y, "max_following_error": r.max_following_error,
                "rms_following_error": r.rms_following_error, "overshoot": r.overshoot,
                "settling_s": r.settling_s, "rest_swing": r.rest_swing,
                "not_at_rest": r.not_at_rest, "trip_reason": r.trip_reason,
            } for r in results],
            "sn": {axis: sn},
        })
        return 0
    g = gains.as_dict()
    print(f"{axis} ({args.motor}), KP={g['KP']:g} KI={g['KI']:g} KL={g['KL']:g} "
          f"KF={g['KF']:g}")
    print(f"{'feedrate':>9} {'status':>8} {'y':>9} {'max FE':>8} {'RMS FE':>8} {'at rest':>8}")
    for r in results:
        # Whether the axis came to rest in the stroke's dwells (docs/campaigns.md, "Coming to
        # rest"): a tripped run is not checked.
        rest = "-" if r.rest_swing is None else ("no" if r.not_at_rest else "yes")
        print(f"{r.request.feedrate:>9g} {r.status:>8} {r.y:>9.5f} "
              f"{r.max_following_error:>8.0f} {r.rms_following_error:>8.1f} {rest:>8}")
    print(f"S/N (smaller-the-better): {sn:.2f} dB")
    return 0


def _number(value: float) -> float | int:
    return int(value) if float(value).is_integer() else value


def _write_csv(results: list[Any], path: str) -> None:
    import pandas as pd

    frames = []
    for r in results:
        frame = r.to_pandas().reset_index()
        frame.insert(0, "feedrate", r.request.feedrate)
        frame.insert(0, "axis", r.request.axis)
        frames.append(frame)
    from taguchi_tune.io.output import atomic_output

    with atomic_output(path) as handle:
        pd.concat(frames).to_csv(handle, index=False, lineterminator="\n")


def _plot(results: list[Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_p, ax_v) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for r in results:
        label = f"{r.request.feedrate:g} pulse/50 ms"
        ax_p.plot(r.log_t_s, r.log_command - r.log_position, label=label)
        ax_v.plot(r.log_t_s, r.log_velocity_command - r.log_velocity_actual, label=label)
    ax_p.set_ylabel("position error (pulse)")
    ax_v.set_ylabel("velocity error (pulse/50 ms)")
    ax_v.set_xlabel("time (s)")
    ax_p.set_title(f"{results[0].request.axis}: position and velocity errors (cf. paper Fig. 6)")
    ax_p.legend()
    fig.tight_layout()
    from taguchi_tune.io.output import save_figure

    save_figure(fig, path)
