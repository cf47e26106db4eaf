"""An injected clock for the stores' tests: each call one second later, from 2000-01-01 UTC."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta


class FakeClock:
    """Each call one second later, from 2000-01-01 UTC."""

    def __init__(self) -> None:
        self.now = datetime(2000, 1, 1, tzinfo=UTC)

    def __call__(self) -> datetime:
        self.now += timedelta(seconds=1)
        return self.now
