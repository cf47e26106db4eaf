#!/usr/bin/env python3
"""Compare two campaign stores row by row: are two demo runs' results identical?

``python bench/demo_identical.py A.sqlite B.sqlite [--json]`` reads both stores (read-only)
and compares every experiment — key, request, status, y, per-axis y, metrics, message and the
decoded traces (names, dtypes, shapes and bytes) — and every stage — index, name, kind,
study, parent, plan, analysis, decision, confirmation and status — and prints one SHA-256
over all of them per store, the number of rows and stages that differ, and the first few
differences. Timestamps, attempts and the campaign's elapsed time are not compared (they
differ from run to run by nature). Exit status 0 when both stores are identical, 1 if not.

Typical use (docs/benchmarks.md): ``taguchi-tune demo --no-report --out OLD`` with the code
before (``PYTHONPATH`` on a ``git archive`` of its ``src``), the same with this code into
``NEW``, then ``python bench/demo_identical.py OLD/*.sqlite NEW/*.sqlite``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from typing import Any


def _canonical(value: Any) -> str:
    def plain(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return repr(v)
        if isinstance(v, float):
            return v.hex()  # every bit, not a rounded decimal
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if hasattr(v, "__dataclass_fields__"):
            return plain({f: getattr(v, f) for f in v.__dataclass_fields__})
        if hasattr(v, "item") and getattr(v, "shape", None) == ():
            return plain(v.item())
        return v

    return json.dumps(plain(value), sort_keys=True, default=repr)


def _read(path: str) -> tuple[dict[str, str], dict[int, str]]:
    from taguchi_tune.campaign.store import CampaignStore

    rows: dict[str, str] = {}
    stages: dict[int, str] = {}
    with CampaignStore.open(path, readonly=True) as store:
        for st in store.stages():
            stages[st.index] = _canonical(
                [st.name, st.kind, st.study, st.parent, st.plan, st.analysis, st.decision,
                 st.confirmation, st.status])
        stage_index = {st.id: st.index for st in store.stages()}
        for rec in store.experiments():
            digest = hashlib.sha256()
            if rec.has_traces:
                for name, arr in sorted(store.traces(rec.id).items()):
                    digest.update(f"{name}|{arr.dtype.str}|{arr.shape}|".encode())
                    digest.update(arr.tobytes())
            rows[rec.key] = _canonical(
                [stage_index[rec.stage_id], rec.seq, rec.request, rec.status, rec.y,
                 rec.y_axes, rec.metrics, rec.message, digest.hexdigest()])
    return rows, stages


def _sha(rows: dict[str, str], stages: dict[int, str]) -> str:
    h = hashlib.sha256()
    for key in sorted(rows):
        h.update(key.encode() + b"\0" + rows[key].encode() + b"\n")
    for index in sorted(stages):
        h.update(str(index).encode() + b"\0" + stages[index].encode() + b"\n")
    return h.hexdigest()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    args = parser.parse_args()
    rows_a, stages_a = _read(args.a)
    rows_b, stages_b = _read(args.b)
    row_diff = sorted(k for k in rows_a.keys() | rows_b.keys() if rows_a.get(k) != rows_b.get(k))
    stage_diff = sorted(i for i in stages_a.keys() | stages_b.keys()
                        if stages_a.get(i) != stages_b.get(i))
    doc = {
        "experiments": [len(rows_a), len(rows_b)],
        "stages": [len(stages_a), len(stages_b)],
        "sha256": [_sha(rows_a, stages_a), _sha(rows_b, stages_b)],
        "experiments_differing": len(row_diff),
        "stages_differing": len(stage_diff),
        "first_differing_experiments": row_diff[:5],
        "first_differing_stages": stage_diff[:5],
    }
    doc["identical"] = not row_diff and not stage_diff
    print(json.dumps(doc) if args.json else json.dumps(doc, indent=1))
    return 0 if doc["identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
