"""Lost log rows and starved commands are detected and reported, not silently measured."""

from __future__ import annotations

from pathlib import Path

from hal_helpers import EXAMPLES, UserHal, backend, request


def _rig(tmp_path: Path, streamer_depth: int, sampler_depth: int) -> UserHal:
    text = (EXAMPLES / "attach-axis.hal").read_text()
    text = text.replace("streamer depth=1024", f"streamer depth={streamer_depth}")
    text = text.replace("sampler depth=16384", f"sampler depth={sampler_depth}")
    path = tmp_path / "rig.hal"
    path.write_text(text)
    return UserHal(path, tmp_path / "user")


def _one_experiment(tmp_path: Path, streamer_depth: int, sampler_depth: int):
    """One attach-mode experiment on a rig with the given queue depths (the rig stopped after)."""
    hal = _rig(tmp_path, streamer_depth, sampler_depth)
    try:
        b = backend(tmp_path, "attach")
        try:
            return b.run_batch([request()])[0]
        finally:
            b.close()
    finally:
        hal.stop()


def test_sampler_overruns_fail_the_experiment(tmp_path: Path) -> None:
    o = _one_experiment(tmp_path, 1024, 2)  # the reader cannot keep up with a 2-row log queue
    assert o.status == "failed", o.message
    assert o.metrics["sampler_overruns"] > 0, (o.message, o.metrics)
    assert "log rows (overruns)" in o.message


def test_streamer_underruns_are_reported(tmp_path: Path) -> None:
    o = _one_experiment(tmp_path, 4, 16384)  # a few commands ahead of the servo thread at most
    assert o.metrics.get("stream_underruns", 0) > 0, o.message
    assert "streamer underruns" in o.message
