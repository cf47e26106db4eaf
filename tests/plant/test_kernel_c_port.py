"""The kernel against its C port (``bench/c_axis/axis_kernel.c``), bit for bit.

The C port is an independent, plainly scalar implementation of the kernel's single-axis path
(same model, noise generator and arithmetic order, docs/benchmarks.md); the kernel's lane-
blocked layout must give the same bits on every lane, on the benchmark's lanes (Table 1, final,
stage-3 and tripping gains at the three feedrates) and on random gains that saturate and trip.
"""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "kernel_c_vs_numba.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("kernel_c_vs_numba", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def port(bench, tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is needed for the C-port reference"
    return bench.build(cc, tmp_path_factory.mktemp("c_axis"), ("-O2", "-ffp-contract=off"))


def test_benchmark_lanes_are_bit_identical(bench, port) -> None:
    d = bench.inputs(30)
    raw = bench.run_numba(d)
    diff, identical = bench.compare(raw, bench.run_c(port, d))
    assert identical and diff == 0.0
    assert np.any(raw.status != 0) and np.any(raw.status == 0)


def test_random_gains_are_bit_identical(bench, port) -> None:
    d = bench.inputs(37)
    rng = np.random.default_rng(7)
    n = d["gains"].shape[0]
    d["gains"] = np.stack([np.exp(rng.uniform(np.log(20.0), np.log(900.0), n)),
                           rng.uniform(0.0, 30.0, n), rng.uniform(0.0, 20000.0, n),
                           rng.uniform(0.0, 2500.0, n), rng.uniform(0.0, 800.0, n)], axis=1)
    d["seeds"] = rng.integers(0, 1 << 40, n)
    raw = bench.run_numba(d)
    diff, identical = bench.compare(raw, bench.run_c(port, d))
    assert identical and diff == 0.0
    assert np.any(raw.status != 0) and np.any(raw.status == 0)
