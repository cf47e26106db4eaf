"""Frozen records read from a campaign store, and the encodings of their JSON and trace columns."""

from __future__ import annotations

import io
import json
import math
import sqlite3
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from taguchi_tune.backends.base import OUTCOME_STATUSES, ExperimentRequest

__all__ = [
    "CampaignRecord",
    "ExperimentRecord",
    "StageRecord",
    "decode_traces",
    "dump_json",
    "encode_traces",
    "load_json",
]


def _plain(value: Any) -> Any:
    # The exact built-in types first (most of a stored document): an ABC check such as
    # isinstance(value, Mapping) costs several times a type comparison. Subclasses fall
    # through to the general rules below, so the result is the same.
    kind = type(value)
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is dict:
        return {str(k): _plain(v) for k, v in value.items()}
    if kind is list or kind is tuple:
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return _plain(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN; a non-finite metric is stored as null
    return value


def dump_json(value: Any, ordered: bool = True) -> str:
    """JSON text of a stored document (numpy values made plain, NaN -> null).

    Keys keep their order (``ordered=False`` sorts them): requests, plans, decisions and the
    configuration keep the campaign file's factor and axis order, which decides array columns
    and the order of every table; the documents are built deterministically, so equal plans
    give equal text.
    """
    return json.dumps(_plain(value), sort_keys=not ordered, separators=(",", ":"),
                      allow_nan=False)


def load_json(text: str | None) -> Any:
    """Inverse of :func:`dump_json`; ``None`` stays ``None``."""
    return None if text is None else json.loads(text)


_TRACES_MAGIC = b"TTTR1\n"
_TRACE_LEVEL = 1


def trace_arrays(traces: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray] | None:
    """The arrays a trace document holds: each C-ordered and at least 1-D (the caller's own
    array where it already is one: copy it to keep it), or ``None`` when there are none.
    :func:`decode_traces` of :func:`encode_traces` gives these back, bit for bit, dtype and
    shape included.

    Raises
    ------
    TypeError
        When an array holds Python objects.
    """
    if not traces:
        return None
    out: dict[str, np.ndarray] = {}
    for name, values in traces.items():
        array = np.ascontiguousarray(values)
        if array.dtype.hasobject:
            raise TypeError(f"trace {name!r} holds Python objects; traces are numeric arrays")
        out[str(name)] = array
    return out


def encode_traces(traces: Mapping[str, np.ndarray] | None) -> bytes | None:
    """Traces as one zlib-compressed document, or ``None``.

    The document is ``TTTR1\n``, a 4-byte little-endian header length, a JSON header listing
    ``[name, dtype, shape]`` per array, then the arrays' bytes back to back (C order); it is
    compressed once as a whole at a fast level. This costs a third of an ``.npz`` archive on
    the campaign's hot path (one zip member and ``.npy`` header per array there), needs no
    pickling to read, and the traces (float32 at the 50 ms log) compress as well.
    """
    arrays = trace_arrays(traces)
    if arrays is None:
        return None
    header: list[list[Any]] = []
    parts: list[bytes] = []
    for name, array in arrays.items():
        header.append([name, array.dtype.str, list(array.shape)])
        parts.append(array.tobytes())
    head = json.dumps(header, separators=(",", ":")).encode()
    document = b"".join([_TRACES_MAGIC, len(head).to_bytes(4, "little"), head, *parts])
    return zlib.compress(document, _TRACE_LEVEL)


def decode_traces(blob: bytes | None) -> dict[str, np.ndarray]:
    """Inverse of :func:`encode_traces` (empty dict when there are none); never unpickles.

    Also reads the ``.npz`` blobs of earlier stores: zlib-compressed (``np.savez``) or a plain
    zip-compressed archive (``np.savez_compressed``).
    """
    if blob is None:
        return {}
    raw = blob if blob[:2] == b"PK" else zlib.decompress(blob)
    if not raw.startswith(_TRACES_MAGIC):
        with np.load(io.BytesIO(raw), allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    start = len(_TRACES_MAGIC) + 4
    end = start + int.from_bytes(raw[len(_TRACES_MAGIC):start], "little")
    out: dict[str, np.ndarray] = {}
    offset = end
    for name, dtype, shape in json.loads(raw[start:end]):
        kind = np.dtype(dtype)
        count = int(np.prod(shape, dtype=np.int64))
        values = np.frombuffer(raw, dtype=kind, count=count, offset=offset)
        out[name] = values.reshape(shape).copy()  # writable, as np.load's arrays are
        offset += count * kind.itemsize
    if offset != len(raw):
        raise ValueError("traces document is truncated or has trailing bytes")
    return out


@lru_cache(maxsize=8192)
def _request(text: str) -> ExperimentRequest:
    """The request of a stored ``request_json`` text, parsed and checked once.

    A campaign reads each experiment row several times (planning, the history of every
    proposal, the summary); the request is frozen and depends only on its text, so equal texts
    share one request.
    """
    return ExperimentRequest.from_dict(load_json(text))


@dataclass(frozen=True)
class CampaignRecord:
    """The campaign row: what was run (config and original TOML text) and how it stands.

    Attributes
    ----------
    name, config, source_text
        The campaign's name, its validated configuration and the TOML text it came from.
    created_at, updated_at
        ISO 8601 UTC timestamps.
    status
        ``"running"``, ``"complete"`` or ``"failed"``.
    summary
        The summary document written when the campaign completes (``None`` before).
    writer
        The taguchi-tune version that created the store.
    failure
        Why a failed campaign stopped (the experiments' own messages); ``None`` otherwise.
    elapsed_s
        Seconds every process that worked on the campaign spent on it, added up.
    backend
        The backend's :meth:`describe` document (plant, units, details) of the last run.
    """

    name: str
    config: dict[str, Any]
    source_text: str
    created_at: str
    updated_at: str
    status: str
    summary: Any
    writer: str
    failure: str | None = None
    elapsed_s: float = 0.0
    backend: Any = None

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> CampaignRecord:
        """Build from a ``campaign`` row."""
        return cls(
            name=row["name"],
            config=load_json(row["config_json"]),
            source_text=row["source_text"],
            created_at=row["created_at"],
            updated_at=row["updated_at"],
            status=row["status"],
            summary=load_json(row["summary_json"]),
            writer=row["writer"],
            failure=row["failure"],
            elapsed_s=float(row["elapsed_s"]),
            backend=load_json(row["backend_json"]),
        )


@dataclass(frozen=True)
class StageRecord:
    """One stage of a campaign (e.g. "DOE-I M5 stage 2"), its plan and what came of it.

    Attributes
    ----------
    id, index
        Store id and 0-based position in the campaign (unique; the planning key).
    name, kind
        Display name and the stage's role: ``"baseline"``, ``"stage"``, ``"confirmation"`` or
        ``"trial"`` (:data:`taguchi_tune.tuning.base.Role`).
    study, parent
        The study it belongs to (``"doe1/M5"``) and the index of the stage it follows up (a
        confirmation's stage), or ``None``.
    plan
        Level windows, array and assignment, as the engine wrote them.
    analysis, decision, confirmation
        Documents the engine adds as the stage proceeds (``None`` until then).
    status
        ``"planned"``, ``"running"`` or ``"done"``.
    """

    id: int
    index: int
    name: str
    kind: str
    plan: Any
    study: str
    parent: int | None
    analysis: Any
    decision: Any
    confirmation: Any
    status: str
    created_at: str
    updated_at: str

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> StageRecord:
        """Build from a ``stage`` row."""
        return cls(
            id=row["id"],
            index=row["idx"],
            name=row["name"],
            kind=row["kind"],
            plan=load_json(row["plan_json"]),
            study=row["study"],
            parent=row["parent"],
            analysis=load_json(row["analysis_json"]),
            decision=load_json(row["decision_json"]),
            confirmation=load_json(row["confirmation_json"]),
            status=row["status"],
            created_at=row["created_at"],
            updated_at=row["updated_at"],
        )


@dataclass(frozen=True)
class ExperimentRecord:
    """One experiment as stored: its request and, once finished, its immutable result.

    Attributes
    ----------
    id, stage_id, seq, key
        Store id, owning stage, position within the stage's plan, campaign-unique key.
    request
        The request exactly as planned.
    status
        ``pending -> running -> done | failed | tripped``.
    y, y_axes, metrics, message
        The outcome (``None`` / empty until finished).
    attempts
        How many times the experiment was started; above 1 means an earlier start was
        interrupted (crash, kill) and the experiment was repeated.
    has_traces
        Whether traces are stored (read them with ``CampaignStore.traces``).
    """

    id: int
    stage_id: int
    seq: int
    key: str
    request: ExperimentRequest
    status: str
    y: float | None
    y_axes: dict[str, float] | None
    metrics: dict[str, Any]
    message: str
    attempts: int
    has_traces: bool
    created_at: str
    started_at: str | None
    finished_at: str | None

    @property
    def finished(self) -> bool:
        """Whether the experiment reached a final state (done, failed or tripped)."""
        return self.status in OUTCOME_STATUSES

    def ran(self, gains: Mapping[str, Mapping[str, float]]) -> bool:
        """Whether this experiment ran ``gains`` on every axis they name (a machine run is
        matched as a whole)."""
        return all(dict(self.request.gains.get(a, {})) == dict(g) for a, g in gains.items())

    def y_of(self, axis: str) -> float | None:
        """The measured y of one axis (its ``y_axes`` entry, else ``y``); None unless done."""
        if self.status != "done":
            return None
        if self.y_axes:
            value = self.y_axes.get(axis)
            return None if value is None else float(value)
        return None if self.y is None else float(self.y)

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> ExperimentRecord:
        """Build from an ``experiment`` row (the traces blob is not loaded)."""
        return cls(
            id=row["id"],
            stage_id=row["stage_id"],
            seq=row["seq"],
            key=row["key"],
            request=_request(row["request_json"]),
            status=row["status"],
            y=row["y"],
            y_axes=load_json(row["y_axes_json"]),
            metrics=load_json(row["metrics_json"]) or {},
            message=row["message"],
            attempts=row["attempts"],
            has_traces=bool(row["has_traces"]),
            created_at=row["created_at"],
            started_at=row["started_at"],
            finished_at=row["finished_at"],
        )
