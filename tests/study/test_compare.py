"""The comparison study on Dask: same results in-process and on a LocalCluster of 2 workers,
held-out keys disjoint from tuning keys, equal budgets, summary statistics (docs/results.md)."""

import json
import os

import numpy as np
import pytest

from taguchi_tune.errors import InputError
from taguchi_tune.study.compare import (
    local_cluster,
    markdown_table,
    run_study,
    study_from_dict,
    study_tasks,
    summarise,
)
from taguchi_tune.study.runner import (
    Task,
    heldout_not_at_rest,
    heldout_sn,
    paper_campaign,
    run_task,
)
from taguchi_tune.tuning.base import StudySpec

STUDY = {"plants": ["M5"], "budgets": [33], "repetitions": 2, "heldout": 1,
         "methods": {"taguchi": {"strategy": "taguchi"},
                     "random": {"strategy": "random", "options": {"batch": 5}}},
         "best_known": {"methods": ["random"], "budget": 48, "repetitions": 1}}


@pytest.fixture(scope="module")
def study():
    return study_from_dict(STUDY)


@pytest.fixture(scope="module")
def local(study):
    return run_study(study_tasks(study))


def test_two_dask_workers_give_the_in_process_results(study, local):
    distributed = pytest.importorskip("distributed")
    with local_cluster(2) as cluster, distributed.Client(cluster) as client:
        # The kernels' threads share the cores among the workers (numba reads it at import).
        threads = client.run(lambda: __import__("numba").config.NUMBA_NUM_THREADS)
        assert sorted(threads.values()) == [max(1, (os.cpu_count() or 1) // 2)] * 2
        # glibc's allocator as in any process (no MALLOC_TRIM_THRESHOLD_, which fixes the mmap
        # threshold), and one BLAS thread as distributed's nanny sets it.
        env = client.run(lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_",
                                                                 "OPENBLAS_NUM_THREADS")})
        assert all(e == {"MALLOC_TRIM_THRESHOLD_": None, "OPENBLAS_NUM_THREADS": "1"}
                   for e in env.values()), env
        seen = []
        results = run_study(study_tasks(study), client,
                            lambda done, total, r: seen.append((done, total)))
        assert len(client.scheduler_info()["workers"]) == 2
    assert [r.to_dict() for r in results] == [r.to_dict() for r in local]
    assert seen[-1] == (len(local), len(local))


def test_equal_budgets_and_trips_counted(local):
    for r in local:
        if r.task.rep < 1000:
            assert r.experiments <= 33
    # Taguchi's one stage: 3 baseline + 9 rows x 3 + confirmation x 3 = 33.
    assert {r.experiments for r in local if r.task.method == "taguchi"} == {33}
    assert all(r.tripped + r.failed <= r.experiments for r in local)


def test_trips_are_counted_not_dropped():
    # A box where every gain set trips the simulated drive (gains far past stability): all 30
    # of random's trials trip, none fails, and it keeps the measured start (Table 1's M5).
    wild = {"KP": [1500, 2000], "KI": [60, 100], "KL": [20000, 32767], "KF": [0, 100]}
    r = run_task(Task("w", "random", {"options": {"batch": 5, "bounds": wild}}, "M5", 33, 0, 1))
    assert (r.experiments, r.tripped, r.failed) == (33, 30, 0)
    assert r.gains == {"M5": {"KP": 80.0, "KI": 4.0, "KL": 800.0, "KF": 100.0}}
    assert r.heldout_tripped == 0  # the start holds at every held-out repeat
    # A box of calm gains near the start: nothing trips.
    calm = {"KP": [60, 90], "KI": [1, 3], "KL": [500, 900], "KF": [100, 250]}
    r = run_task(Task("c", "random", {"options": {"batch": 5, "bounds": calm}}, "M5", 33, 0, 1))
    assert (r.experiments, r.tripped, r.failed) == (33, 0, 0)
    # The held-out count: the wild corner trips at every noise level of every repeat.
    spec = StudySpec("t", "t", ("M5",), paper_campaign().factor_list, "feedrate",
                     (1350.0, 4000.0, 6800.0), "axis")
    _, bad = heldout_sn(spec, {"M5": {"KP": 2000.0, "KI": 100.0, "KL": 32767.0, "KF": 0.0}}, 2)
    assert bad == 6


def test_repetitions_see_other_noise_but_the_same_plant():
    a = run_task(Task("t", "taguchi", {}, "M5", 33, 0, 1))
    b = run_task(Task("t", "taguchi", {}, "M5", 33, 1, 1))
    again = run_task(Task("t", "taguchi", {}, "M5", 33, 0, 1))
    assert a.to_dict() == again.to_dict()
    assert a.tuning_sn != b.tuning_sn


def test_summary_median_spread_gap(study, local):
    summary = summarise(study, local)
    rows = {r["method"]: r for r in summary["rows"]}
    sn = sorted(r.heldout_sn for r in local if r.task.method == "random" and r.task.rep < 1000)
    assert rows["random"]["median_sn"] == pytest.approx(np.median(sn))
    assert rows["random"]["min_sn"] == sn[0] and rows["random"]["max_sn"] == sn[-1]
    best = max(r.heldout_sn for r in local)
    assert summary["best_known_sn"]["M5"] == best
    assert rows["taguchi"]["gap_db"] == pytest.approx(best - rows["taguchi"]["median_sn"])
    assert "| 33 | M5 | taguchi |" in markdown_table(summary)
    json.dumps(summary)


def test_a_final_that_does_not_come_to_rest_is_left_out_of_the_best_known(study, local):
    """docs/results.md, "M2's best-known is a limit cycle": the gains score 27.6 dB on the
    index, every re-evaluation run of them swings at rest; a final like it is reported, not
    taken as the best-known."""
    from dataclasses import replace

    spec = StudySpec("t", "t", ("M2",), paper_campaign().factor_list, "feedrate",
                     (1350.0, 4000.0, 6800.0), "axis")
    cycle = {"M2": {"KP": 101.0, "KI": 18.0, "KL": 4144.0, "KF": 2250.0}}
    still = {"M2": {"KP": 190.0, "KI": 0.0, "KL": 9647.0, "KF": 1396.0}}
    assert heldout_not_at_rest(spec, cycle, 2) == 6
    assert heldout_not_at_rest(spec, still, 2) == 0
    assert heldout_sn(spec, cycle, 2)[0] > heldout_sn(spec, still, 2)[0]

    clean = max(r.heldout_sn for r in local)
    first = next(r for r in local if r.task.method == "random" and r.task.rep < 1000)
    restless = replace(first, heldout_sn=clean + 1.0, heldout_not_at_rest=3)
    summary = summarise(study, [restless if r is first else r for r in local])
    assert summary["best_known_sn"]["M5"] == pytest.approx(
        max(r.heldout_sn for r in local if r is not first))
    assert summary["best_not_at_rest_sn"] == {"M5": clean + 1.0}
    rows = {r["method"]: r for r in summary["rows"]}
    assert rows["random"]["not_at_rest"] == 1 and rows["taguchi"]["not_at_rest"] == 0
    text = markdown_table(summary)
    assert "Finals that do not come to rest" in text and "M5 random at 33: 1 of" in text
    assert restless.to_dict()["heldout_not_at_rest"] == 3


def test_bad_study_files_are_input_errors():
    with pytest.raises(InputError, match="plant"):
        study_from_dict(STUDY | {"plants": ["M9"]})
    with pytest.raises(InputError, match="unknown strategy"):
        study_from_dict(STUDY | {"methods": {"x": {"strategy": "annealing"}}})
    with pytest.raises(InputError, match="unknown key"):
        study_from_dict(STUDY | {"repetition": 3})


def test_design_of_experiment_two_task_on_the_connected_machine():
    # One Taguchi stage of the paper's layout (3 + 9 x 3 + 3 = 33 machine runs) and a
    # Nelder-Mead run at the same number, both from the same Design of Experiment I gains.
    taguchi = run_task(Task("t", "taguchi", {}, "machine (paper)", 33, 0, 1, design="paper"))
    peer = run_task(Task("n", "nelder-mead", {}, "machine (paper)", 33, 0, 1, design="paper"))
    assert set(taguchi.gains) == set(peer.gains) == {f"M{i}" for i in range(1, 9)}
    assert taguchi.experiments == 33 and peer.experiments <= 33
    assert np.isfinite(taguchi.heldout_sn) and np.isfinite(peer.heldout_sn)
    study = study_from_dict(STUDY | {"doe2": {"designs": ["paper", "joint"], "repetitions": 1}})
    machine = [t for t in study_tasks(study) if t.design != "axis"]
    assert {(t.design, t.budget) for t in machine} == {("paper", 63), ("joint", 495)}


def test_design_of_experiment_two_methods_per_design():
    study = study_from_dict(STUDY | {"doe2": {"designs": ["paper", "joint"], "repetitions": 2,
                                              "methods": {"joint": ["taguchi"]}}})
    machine = [(t.design, t.method) for t in study_tasks(study) if t.design != "axis"]
    assert sorted(set(machine)) == [("joint", "taguchi"), ("paper", "random"),
                                    ("paper", "taguchi")]
    assert len(machine) == 6
    with pytest.raises(InputError, match="doe2.methods"):
        study_from_dict(STUDY | {"doe2": {"designs": ["paper"], "methods": ["gpx"]}})


@pytest.mark.parametrize(("change", "message"), [
    ({"budgets": ["40"]}, "study, key 'budgets.0': text where a number is expected"),
    ({"budgets": [float("nan")]}, "study, key 'budgets.0': nan is not a finite number"),
    ({"repetitions": 2.5}, "study, key 'repetitions'"),
    ({"heldout": True}, "study, key 'heldout': a boolean where a number is expected"),
    ({"methods": {"x": 5}}, "study, key 'methods.x': Input should be a valid dictionary"),
    ({"methods": {"t": {"strategy": "taguchi", "rule": {"step_growth": "3"}}}},
     "study, key 'methods.t.rule.step_growth': text where a number is expected"),
    ({"best_known": {"methods": ["zz"]}}, "study, key 'best_known.methods.0': 'zz' is not"),
])
def test_a_study_given_as_a_mapping_is_checked_like_the_file(change, message):
    with pytest.raises(InputError) as err:
        study_from_dict(STUDY | change)
    assert str(err.value).startswith(message)
