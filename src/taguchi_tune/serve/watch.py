"""Watching stores: when to read them again, and the pages' data, built once per change.

A store is read again only when its files changed (the size and modification time of
``F.sqlite`` and ``F.sqlite-wal``, which every commit touches). What is built from a read
comes in three parts, each paced by the CPU time its last build took (``time.thread_time``:
a loaded machine stretches wall time, not the work) against its share of ``duty`` (by
default 3 % of one core for one store, all parts together):

* the read and the text sections (:func:`.views.text_sections`: counts, progress, stages,
  the latest experiment, trips), half of it - milliseconds, so the progress moves every
  ``poll_s`` or so;
* the figures (:func:`.views.figure_sections`: S/N history, latest traces), a quarter - a
  tenth of a second each to draw, so they lag the text on a fast campaign;
* the report part (:func:`.views.report_fragment`), a quarter, built again only when a stage,
  the campaign's status or its summary changed, or every ``report_s`` while results keep
  coming - and only when its CPU since the first look plus the build's foreseen cost (the
  last build's, and as much as a concluded stage's figures took per stage concluded since)
  fits the quarter of the time watched, since one build can draw many stages' figures.

Only a store a campaign writes is paced (once it ends, the last state is built at once). So a
live view takes a bounded share of one core however fast a campaign commits and however
many browsers watch it - they all get the same built page. Each read opens the store
read-only for a few milliseconds (:mod:`.reading`) and decodes only the rows that changed;
nothing is written, and the ``-wal`` and ``-shm`` files a read beside a closing writer keeps
are removed once it has gone (:func:`.reading.tidy`). A store that disappears, or whose name
now points to another file (another inode), is said so on its page.

Every build runs in one worker thread at a time (matplotlib is not thread-safe).
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from taguchi_tune.campaign.eta import Estimate, estimate, experiment_budget
from taguchi_tune.serve import views
from taguchi_tune.serve.reading import Look, Rows, look, sidecars, tidy

__all__ = ["CampaignWatch", "DUTY", "Stats"]

#: The share of one core a watched store's builds take at most (all parts together).
DUTY = 0.03
#: How ``duty`` is shared between the parts (see the module notes).
_SHARE = {"read": 0.5, "figures": 0.25, "report": 0.25}

Fingerprint = tuple[tuple[int, int, int, int] | None, tuple[int, int] | None]


def _stat(path: str) -> tuple[int, int, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def fingerprint(path: str) -> Fingerprint:
    """What changes when the store changes: the file's identity, size and time, and its WAL's."""
    wal = _stat(f"{path}-wal")
    return _stat(path), None if wal is None else (wal[2], wal[3])


@dataclass
class Stats:
    """What the watch cost: reads, builds and how long the store was held open."""

    reads: int = 0
    rows_decoded: int = 0
    builds: int = 0
    figure_builds: int = 0
    report_builds: int = 0
    held_s_max: float = 0.0
    held_s_total: float = 0.0
    report_read_s_max: float = 0.0
    build_s_total: float = 0.0  # CPU seconds of every build (reads, sections, report)

    def to_dict(self) -> dict[str, Any]:
        """As JSON."""
        return dict(self.__dict__)


@dataclass
class _State:
    version: int = 0
    look: Look | None = None
    eta: Estimate | None = None
    row: dict[str, Any] = field(default_factory=dict)
    read: int = 0  # bumped by every read
    sections: dict[str, str] = field(default_factory=dict)
    sections_of: int = -1
    figures_of: int = -1
    report: str = ""
    report_version: int = 0
    report_key: Any = None
    notice: str = ""


class CampaignWatch:
    """The live state of one store.

    Parameters
    ----------
    name, path
        The store's address and its resolved file (:class:`~.catalog.Entry`).
    poll_s
        The shortest time between two reads of a changing store.
    duty
        The largest share of one core (CPU time) spent on this store: reads, sections,
        figures and report part together.
    report_s
        While results keep coming, the report part is rebuilt at least this often.
    """

    def __init__(self, name: str, path: str, *, poll_s: float = 0.5, duty: float = DUTY,
                 report_s: float = 10.0) -> None:
        self.name, self.path = name, path
        self.poll_s, self.duty, self.report_s = poll_s, duty, report_s
        self.stats = Stats()
        self.cache = views.SvgCache()
        self._state = _State()
        self._fp: Fingerprint | None = None
        self._identity: tuple[int, int] | None = None
        self._budget: tuple[Any, int | None] | None = None
        self.rows = Rows()
        self._read_at = -1e9
        self._figures_at = -1e9
        self._report_at = -1e9
        self._last_build_s = 0.0
        self._last_figures_s = 0.0
        self._last_report_s = 0.0
        self._since = time.monotonic()  # the report part's CPU share is counted from here
        self._report_spent = 0.0  # CPU of the report builds while a campaign wrote the store
        self._report_stages = 0  # stages concluded at the last report build
        self._stage_s = 0.3  # foreseen CPU per newly concluded stage (learned)
        # The event of the current version: (version, every section, (the version before,
        # only the sections that changed since)) - see payload().
        self._payload: tuple[int, bytes, tuple[int, bytes] | None] | None = None
        self._sent: tuple[int, dict[str, str]] | None = None
        self._page: tuple[int, bytes] | None = None
        self._report_bytes: tuple[int, bytes] | None = None
        self._lock = threading.Lock()
        self.untidy = False  # a read may have left SQLite's -wal and -shm files (see tidy)

    # ------------------------------------------------------------------------- reading
    @property
    def version(self) -> int:
        """Bumped whenever what the pages show changed."""
        return self._state.version

    def _wait(self, part: str, spent: float) -> float:
        """Seconds between two builds of ``part`` whose last one took ``spent`` CPU seconds:
        paced only while a campaign writes the store (then it competes with the campaign),
        so the final state is shown at once."""
        found = self._state.look
        if found is not None and not found.writer:
            return self.poll_s
        share = self.duty * _SHARE[part]
        return max(self.poll_s, spent / share if share > 0 else 0.0)

    def _estimate(self, found: Look) -> Estimate | None:
        record = found.campaign
        if record is None or not isinstance(record.config, dict):
            return None
        key = json.dumps(record.config, sort_keys=True)
        if self._budget is None or self._budget[0] != key:
            try:
                from taguchi_tune.campaign.config import campaign_from_dict

                budget = experiment_budget(campaign_from_dict(record.config, self.path))
            except Exception:  # a stored campaign this release cannot read: no budget
                budget = None
            self._budget = (key, budget)
        return estimate(self._budget[1], found.experiments, record.status == "complete")

    def _identity_changed(self, fp: Fingerprint) -> str:
        state = self._state
        main = fp[0]
        now = datetime.now(UTC).isoformat(timespec="seconds")
        if main is None:
            if state.look is not None and not state.notice.startswith("vanished"):
                return (f"vanished: the store {self.name} is gone (noticed {now}); the page "
                        "shows what was last read")
            return state.notice
        identity = (main[0], main[1])
        if self._identity is not None and identity != self._identity:
            return self._replaced()
        if state.notice.startswith("vanished"):
            return f"reappeared: the store {self.name} is back (noticed {now})"
        return state.notice

    def _replaced(self) -> str:
        self._budget = None
        self.cache = views.SvgCache()
        self.rows = Rows()  # another file's rows: none of the kept ones may be reused
        now = datetime.now(UTC).isoformat(timespec="seconds")
        return (f"replaced: the name {self.name} now names another store file (noticed {now}); "
                "the page shows the new one")

    def refresh(self, sections: bool = True, report: bool = False) -> bool:
        """Read the store again if it changed and the interval allows; build what is asked.

        Parameters
        ----------
        sections
            Build the campaign page's live sections (else only the campaign-list row).
        report
            Keep the report part current too.

        Returns
        -------
        bool
            Whether the pages' data changed (:attr:`version` was bumped).
        """
        with self._lock:
            changed = self._refresh(sections, report)
            if changed or self._payload is None:
                self._payload = self._build_payload()
            self._tidy()
            return changed

    def tidy(self) -> None:
        """Remove the ``-wal`` and ``-shm`` files a read beside a writer left once the writer
        has gone (:func:`.reading.tidy`); tried again on every refresh until none is left."""
        with self._lock:
            self._tidy()

    def _tidy(self) -> None:
        if self.untidy:
            self.untidy = not tidy(self.path)

    def _refresh(self, sections: bool, report: bool) -> bool:
        state = self._state
        now = time.monotonic()
        fp = fingerprint(self.path)
        notice = self._identity_changed(fp)
        changed = notice != state.notice
        state.notice = notice
        if fp[0] is None:
            if changed:
                state.version += 1
            return changed
        self._identity = (fp[0][0], fp[0][1])
        # A running campaign's elapsed time and time left move without a commit.
        stale = (fp != self._fp or changed or state.look is None
                 or (state.look.writer and now - self._read_at >= 5.0))
        if stale and (changed or now - self._read_at >= self._wait("read", self._last_build_s)):
            t0 = time.thread_time()
            self._fp = fp  # taken before the read: a commit during it triggers the next one
            found = look(self.path, self.rows)
            self.untidy = self.untidy or found.writer or bool(sidecars(self.path))
            self._read_at = now
            self.stats.reads += 1
            self.stats.held_s_max = max(self.stats.held_s_max, found.held_s)
            self.stats.held_s_total += found.held_s
            before = state.look.campaign if state.look is not None else None
            if (before is not None and found.campaign is not None
                    and before.created_at != found.campaign.created_at):
                # Another campaign under the same name (its inode may be a reused one).
                state.notice = self._replaced()
                found = look(self.path, self.rows)  # read again, nothing kept from the old
            state.look = found
            state.eta = self._estimate(found)
            state.row = views.progress_row(found, state.eta)
            state.read += 1
            state.version += 1
            self.stats.rows_decoded = self.rows.decoded
            changed = True
            self._last_build_s = time.thread_time() - t0
            self.stats.build_s_total += self._last_build_s
        if sections and state.look is not None and state.sections_of != state.read:
            t0 = time.thread_time()
            state.sections.update(views.text_sections(state.look, state.eta, self.cache))
            state.sections_of = state.read
            self.stats.builds += 1
            spent = time.thread_time() - t0
            self._last_build_s += spent
            self.stats.build_s_total += spent
        if (sections and state.look is not None and state.figures_of != state.read
                and now - self._figures_at >= self._wait("figures", self._last_figures_s)):
            t0 = time.thread_time()
            budget = self._budget[1] if self._budget else None
            state.sections.update(views.figure_sections(state.look, self.cache, budget))
            state.figures_of = state.read
            self._figures_at = now
            self._last_figures_s = time.thread_time() - t0
            self.stats.figure_builds += 1
            self.stats.build_s_total += self._last_figures_s
            state.version += 1
            changed = True
        if report and state.look is not None:
            changed |= self._refresh_report(now)
        return changed

    def _report_key(self) -> tuple[Any, ...]:
        found = self._state.look
        assert found is not None
        record = found.campaign
        stages = tuple((s.index, s.status, s.analysis is not None, s.decision is not None,
                        s.confirmation is not None) for s in found.stages)
        return (self._identity, None if record is None else record.status,
                None if record is None else record.summary is not None, stages, found.error,
                found.damage)

    def _report_affordable(self, now: float) -> bool:
        """Whether the report part may be built now: at once when no campaign writes the
        store; else when the CPU it took since the first look, plus the foreseen cost of this
        build, stays within its share of the time watched. A build draws the figures of every
        stage concluded since the last one (tenths of a second each), so its cost is foreseen
        from the last build and the stages it drew, not only paced after it."""
        found = self._state.look
        if found is None or not found.writer:
            return True
        new = max(self._concluded() - self._report_stages, 0)
        cost = self._last_report_s + new * self._stage_s
        share = self.duty * _SHARE["report"]
        return self._report_spent + cost <= share * (now - self._since)

    def _concluded(self) -> int:
        found = self._state.look
        return 0 if found is None else sum(1 for s in found.stages if s.analysis is not None)

    def _refresh_report(self, now: float) -> bool:
        state = self._state
        key = self._report_key()
        finished = state.row.get("finished")
        first = state.report_key is None
        due = key != (state.report_key or (None,))[0]
        late = (not first and finished != state.report_key[1]
                and now - self._report_at >= self.report_s)
        if not (first or ((due or late) and now - self._report_at >= self.poll_s
                          and self._report_affordable(now))):
            return False
        concluded = self._concluded()
        html, spent = views.report_fragment(self.path, self.cache)
        self.stats.report_builds += 1
        self.stats.report_read_s_max = max(self.stats.report_read_s_max, spent)
        new = concluded - self._report_stages
        if new > 0:  # what one more concluded stage costs (its figures), at most
            self._stage_s = spent / new
        self._report_stages = concluded
        self._last_report_s = spent
        self._report_spent += spent if state.look is not None and state.look.writer else 0.0
        self.stats.build_s_total += spent
        self._report_at = now
        state.report = html
        state.report_key = (key, finished)
        state.report_version += 1
        state.version += 1
        return True

    # -------------------------------------------------------------------------- output
    @property
    def row(self) -> dict[str, Any]:
        """The campaign-list entry (with the store's name and notice)."""
        return {**self._state.row, "store": self.name, "notice": self._state.notice}

    @property
    def sections(self) -> dict[str, str]:
        """The live sections, ``{element id: HTML}``, with the store notice."""
        notice = self._state.notice
        html = "" if not notice else views.render_notice(notice)
        return {**self._state.sections, "live-store": html}

    @property
    def report(self) -> tuple[int, str]:
        """The report part: its version and HTML."""
        return self._state.report_version, self._state.report

    def page(self, build: Callable[[], str]) -> bytes:
        """The campaign page of the current version, built once for every browser that loads
        it (``build`` makes it)."""
        version = self._state.version
        cached = self._page
        if cached is None or cached[0] != version:
            cached = (version, build().encode())
            self._page = cached
        return cached[1]

    def report_bytes(self) -> bytes:
        """The report part, encoded once per version."""
        version, html = self.report
        cached = self._report_bytes
        if cached is None or cached[0] != version:
            cached = (version, html.encode())
            self._report_bytes = cached
        return cached[1]

    def payload(self, last: int = -1) -> tuple[int, bytes]:
        """The server-sent event of the current version for a page that was sent version
        ``last`` (its version and JSON), built once per version for every page that watches.

        A page one version behind gets only the sections that changed (the figures are
        tens of kilobytes and change far less often than the counts); any other, every
        section.
        """
        if self._payload is None:
            return -1, b""
        version, full, delta = self._payload
        if delta is not None and last == delta[0]:
            return version, delta[1]
        return version, full

    def _build_payload(self) -> tuple[int, bytes, tuple[int, bytes] | None]:
        version = self._state.version
        sections = self.sections
        head = {"version": version, "report": self._state.report_version, "row": self.row}
        full = json.dumps({**head, "sections": sections}).encode()
        delta = None
        if self._sent is not None and self._sent[0] != version:
            before = self._sent[1]
            changed = {k: v for k, v in sections.items() if before.get(k) != v}
            delta = (self._sent[0], json.dumps({**head, "sections": changed}).encode())
        self._sent = (version, sections)
        return version, full, delta
