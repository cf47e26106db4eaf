"""The simulator backend's machine batches in chunks: the outcomes of one kernel call.

A large batch of machine runs is simulated chunk by chunk on a worker thread while the caller
commits the chunks before; every lane is independent, so each outcome must be bit for bit
the one the whole batch in a single call gives (``_run_machine``), in request order, with
tripping runs and axis runs mixed in.
"""

import numpy as np

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.simulator import SimulatorBackend, _machine_chunk
from taguchi_tune.plant.eclipse import ACTUATED_AXES, table1_gains

FEEDS = (0.6, 1.2, 2.4)


def _requests(n: int) -> list[ExperimentRequest]:
    base = table1_gains()
    out = []
    for i in range(n):
        # every seventh run four times stiffer than Table 1 and a few eight times (they trip)
        f = 8.0 if i % 9 == 4 else (4.0 if i % 7 == 0 else 1.0 + 0.01 * i)
        gains = {a: {"KP": base[a].kp * f, "KI": base[a].ki * f, "KL": base[a].kl,
                     "KF": base[a].kf} for a in ACTUATED_AXES}
        out.append(ExperimentRequest(key=f"doe2/s1/r{i}/n{i % 3}", axes=ACTUATED_AXES,
                                     gains=gains, mode="machine",
                                     noise={"feedrate_m_per_min": FEEDS[i % 3]}))
    return out


def _same(a, b) -> None:
    assert (a.status, a.y, a.y_axes, a.message) == (b.status, b.y, b.y_axes, b.message)
    assert a.metrics == b.metrics
    assert a.traces.keys() == b.traces.keys()
    for name in a.traces:
        np.testing.assert_array_equal(a.traces[name], b.traces[name])


def test_chunks_give_the_outcomes_of_one_call():
    requests = _requests(20)
    assert _machine_chunk(len(requests)) < len(requests)  # the test runs more than one chunk
    axis = ExperimentRequest(key="doe1/M5/s1/r1/n1", axes=("M5",), mode="axis",
                             gains={"M5": {"KP": 150, "KI": 3, "KL": 1000, "KF": 1200}},
                             noise={"feedrate": 4000.0})
    backend = SimulatorBackend(seed=5)
    whole = backend._run_machine(requests)
    assert {o.status for o in whole} == {"done", "tripped"}
    seen = list(backend.iter_results([requests[0], axis, *requests[1:]]))
    assert [i for i, _ in seen] == [1, 0, *range(2, 21)]  # axis runs first, then in order
    machine = {i: o for i, o in seen if i != 1}
    for j, expected in enumerate(whole):
        _same(machine[0 if j == 0 else j + 1], expected)


def test_chunk_sizes():
    assert _machine_chunk(3) == 3 and _machine_chunk(17) == 17
    assert _machine_chunk(27) == 9 and _machine_chunk(243) == 32
