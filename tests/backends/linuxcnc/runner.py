"""A taguchi-tune process running the LinuxCNC backend, for the crash tests to kill.

``python runner.py MODE STATE_DIR LOCK_FILE MOVES``: builds the backend on the example axis,
prints ``{"agent": pid}`` and then one line per finished slow move.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.linuxcnc import LinuxCNCBackend, LinuxCNCOptions
from taguchi_tune.backends.registry import BackendContext
from taguchi_tune.control.factors import Factor

EXAMPLES = Path(__file__).resolve().parents[3] / "examples" / "linuxcnc"


def main() -> None:
    mode, state, lock, moves = sys.argv[1], Path(sys.argv[2]), sys.argv[3], int(sys.argv[4])
    table = {"kind": "linuxcnc", "mode": mode, "lock_file": lock,
             "axes": {"X": {"pid": "pid.x", "stroke": 20.0}}}
    if mode == "own":
        table["hal_files"] = ["axis.hal"]
    factors = [Factor("Pgain", integer=False, lower=0, upper=200),
               Factor("FF1", integer=False, lower=0, upper=2)]
    backend = LinuxCNCBackend(LinuxCNCOptions.model_validate(table),
                              BackendContext(base_dir=EXAMPLES, state_dir=state, factors=factors))
    assert backend.session.agent is not None
    print(json.dumps({"agent": backend.session.agent.pid}), flush=True)
    requests = [ExperimentRequest(key=f"k{i}", axes=("X",),
                                  gains={"X": {"Pgain": 33.000000000000014 + i, "FF1": 0.8}},
                                  noise={"feedrate": 600.0}) for i in range(moves)]
    try:
        for i, outcome in backend.iter_results(requests):
            print(json.dumps({"i": i, "status": outcome.status}), flush=True)
    finally:
        backend.close()
    print(json.dumps({"closed": True}), flush=True)


if __name__ == "__main__":
    main()
