"""Peers in a real campaign (docs/campaigns.md, "Strategies"): ``strategy = "optuna"`` etc. in
the campaign file, the engine, the store, kill -9 and resume ending like an uninterrupted run."""

import os
import signal
import sqlite3
import subprocess
import time

import pytest
from cli_runs import CLI, done_count, run_json

from tests.paper_campaign import analytic_paper_text

VOLATILE = {"elapsed_s", "counts"}
#: The closed-form backend's model is meant for gains near the paper's: search a box around them.
BOX = "{ KP = [20, 400], KI = [0, 10], KL = [100, 3000], KF = [0, 1500] }"


def campaign(tmp_path, strategy, options):
    text = analytic_paper_text(**{
        'strategy = "taguchi"': f'strategy = "{strategy}"',
        '[doe1.options]\nvertex = "off"': f"[doe1.options]\n{options}",
        # The default (strong) window rule, not the paper-faithful one the file pins.
        "[doe1.rule]\nweak_fraction = 0.12\nbend_narrows = false\nmemory = true\n"
        "accelerate = 1.0\nmax_rise = 0.0\nprecursor = false\ntrip_ceiling = false\n"
        "refine_before_stop = false\nmiss_margin_db = 0.0\nweak_follow = false\n"
        "last_stage_refines = false\nrecentre_best_run = false\n": "",
        "enabled = true": "enabled = false",
        # The Taguchi strategy's own keys: a peer refuses them (unknown keys fail).
        **({} if strategy == "taguchi" else {
            'array = "auto"                  # L9(3^4)\n': "", "max_stages = 4\n": "",
            "min_gain_db = 0.5               # stop when a stage gains less than this\n": ""}),
    })
    path = tmp_path / f"{strategy}.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("strategy", "options"), [
    ("optuna", 'sampler = "tpe"\nbudget = 60\nbounds = BOX'),
    ("nelder-mead", "budget = 60\nbounds = BOX"),
    ("taguchi", 'vertex = "both"'),
])
def test_peer_campaign_kill_nine_then_resume(tmp_path, strategy, options):
    path = campaign(tmp_path, strategy, options.replace("BOX", BOX))
    reference = run_json("run", str(path), "--store", str(tmp_path / "ref.sqlite"), "--json")
    store = tmp_path / "killed.sqlite"
    proc = subprocess.Popen([*CLI, "run", str(path), "--store", str(store), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while done_count(store) < 70 and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.005)
    assert proc.poll() is None, "the campaign finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    resumed = run_json("resume", str(store), "--json")
    strip = lambda d: {k: v for k, v in d.items() if k not in VOLATILE}  # noqa: E731
    assert strip(resumed) == strip(reference)
    with sqlite3.connect(store) as conn:
        per_study = dict(conn.execute(
            "SELECT substr(key, 1, instr(substr(key, 6), '/') + 4), count(*) FROM experiment "
            "GROUP BY 1").fetchall())
    if strategy == "taguchi":
        with sqlite3.connect(store) as conn:
            keys = [k for (k,) in conn.execute("SELECT key FROM experiment")]
        assert any("/confirm/vertex/" in k for k in keys)
        assert any("/confirm/additive/" in k for k in keys)
    else:
        # Every study: 3 baseline experiments + the budget of 60, no more.
        assert set(per_study.values()) == {63}, per_study


def test_unknown_peer_option_is_refused_before_anything_runs(tmp_path):
    path = campaign(tmp_path, "random", "batches = 3")
    proc = subprocess.run([*CLI, "run", str(path), "--store", str(tmp_path / "s.sqlite")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "unknown option" in proc.stderr
