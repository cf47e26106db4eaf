"""The live view's web application (Starlette, served by uvicorn): routes, events, headers.

One background task polls the watched stores (those with a page open, and all of them while a
campaign list is open) every ``poll_s`` in one worker thread, and wakes the event streams when
something changed; each stream sends the one payload built for that version (only the
sections that changed, when the stream sent the version before). So twenty browsers on one
campaign cost twenty small writes per change, not twenty reads of the store.

Only ``GET`` (and ``HEAD``) are answered. A campaign is addressed by its store's name under
PATH and looked up in :class:`~.catalog.Catalog`, never opened by a path taken from the
request. Every response carries the page's Content-Security-Policy, ``nosniff``, no caching,
no referrer and no framing; on a loopback address the ``Host`` header must name it (a page on
another site cannot reach the server through DNS rebinding).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from typing import Any

from taguchi_tune.serve import pages
from taguchi_tune.serve.catalog import Catalog
from taguchi_tune.serve.watch import DUTY, CampaignWatch

__all__ = ["Hub", "create_app", "LOOPBACK_HOSTS"]

#: ``Host`` names accepted when the server listens on a loopback address.
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")

_HEADERS = [
    (b"content-security-policy", pages.CSP_HEADER.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
    (b"cache-control", b"no-store"),
]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]


class Hub:
    """The watched stores of one server, and who watches them.

    Parameters
    ----------
    root
        PATH: a store or a folder of stores.
    poll_s, duty, report_s
        See :class:`~.watch.CampaignWatch`.
    """

    def __init__(self, root: str, *, poll_s: float = 0.5, duty: float = DUTY,
                 report_s: float = 10.0, stopping: Callable[[], bool] = lambda: False) -> None:
        self.root = root
        self.stopping = stopping  # the server is shutting down: end the event streams
        self.catalog = Catalog(root)
        self.poll_s, self.duty, self.report_s = poll_s, duty, report_s
        self.watches: dict[str, CampaignWatch] = {}
        self.pages: dict[str, int] = {}
        self.lists = 0
        self._work = threading.Lock()  # one build at a time: matplotlib is not thread-safe
        self._event: asyncio.Event | None = None
        self._index: tuple[int, bytes] = (0, b"")
        self._index_key: Any = None
        self.closed = False  # shut down: no read starts any more

    # ------------------------------------------------------------------------- watches
    def watch(self, name: str) -> CampaignWatch | None:
        """The watch of the store called ``name`` (``None`` when PATH has no such store)."""
        existing = self.watches.get(name)
        if existing is not None:
            return existing  # kept when the store vanishes, so its page can say so
        entry = self.catalog.lookup(name)
        if entry is None:
            return None
        return self.watches.setdefault(name, CampaignWatch(
            entry.name, entry.path, poll_s=self.poll_s, duty=self.duty,
            report_s=self.report_s))

    def rows(self) -> list[dict[str, Any]]:
        """The campaign list: every store found under PATH, and watched ones that vanished."""
        names = list(self.catalog.entries())
        names += [n for n in self.watches if n not in names]
        return [w.row for n in names if (w := self.watch(n)) is not None]

    def prepare(self, name: str) -> CampaignWatch | None:
        """The watch of ``name`` with its page's data built (a first visit)."""
        watch = self.watch(name)
        if watch is not None:
            with self._work:
                if not self.closed:
                    watch.refresh(sections=True, report=True)
        return watch

    def tick(self, report: bool = False) -> bool:
        """Refresh what someone watches (in the worker thread); whether anything changed.

        ``report``: the report parts of the open pages (a slower build, so done in a tick of
        its own: the live sections never wait for it).
        """
        changed = False
        with self._work:
            if self.closed:
                return False
            for name, count in list(self.pages.items()):
                watch = self.watches.get(name)
                if count > 0 and watch is not None:
                    changed |= watch.refresh(sections=not report, report=report)
            if self.lists > 0 and not report:
                for name in list(self.catalog.entries()):
                    watch = self.watch(name)
                    if watch is not None and self.pages.get(name, 0) == 0:
                        changed |= watch.refresh(sections=False)
                changed |= self._build_index()
        return changed

    def _build_index(self) -> bool:
        rows = self.rows()
        key = json.dumps(rows, sort_keys=True, default=str)
        if key == self._index_key:
            return False
        self._index_key = key
        html = pages.campaign_list(rows, self.catalog.skipped)
        doc = {"version": self._index[0] + 1, "sections": {"campaigns": html}}
        self._index = (self._index[0] + 1, json.dumps(doc).encode())
        return True

    def tidy(self) -> None:
        """Let every watch remove what its reads left beside its store (in the worker
        thread; see :meth:`.watch.CampaignWatch.tidy`)."""
        with self._work:
            for watch in list(self.watches.values()):
                watch.tidy()

    def close(self) -> None:
        """Stop reading: wait for the read in progress, then tidy (at shutdown, so that the
        folder holds only the stores once the server has stopped)."""
        with self._work:
            self.closed = True
        self.tidy()

    # -------------------------------------------------------------------------- events
    async def run(self) -> None:
        """Poll for ever (the application's background task)."""
        while True:
            if self.stopping():
                self.notify()
            elif self.lists or any(self.pages.values()):
                if await asyncio.to_thread(self.tick):
                    self.notify()
                if any(self.pages.values()) and await asyncio.to_thread(self.tick, True):
                    self.notify()
            if any(w.untidy for w in self.watches.values()):  # no page open any more
                await asyncio.to_thread(self.tidy)
            await asyncio.sleep(self.poll_s)

    def notify(self) -> None:
        """Wake every event stream."""
        if self._event is not None:
            event, self._event = self._event, asyncio.Event()
            event.set()

    async def wait(self, timeout: float) -> None:
        """Until the next change, or ``timeout`` seconds."""
        if self._event is None:
            self._event = asyncio.Event()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._event.wait(), timeout)

    async def stream(self, payload: Callable[[int], tuple[int, bytes]], name: str | None
                     ) -> AsyncIterator[bytes]:
        """A server-sent event stream of ``payload(last)`` (one ``update`` event per version;
        ``last``: the version this stream sent before, so that it may send only what
        changed)."""
        if name is None:
            self.lists += 1
        else:
            self.pages[name] = self.pages.get(name, 0) + 1
        try:
            yield b"retry: 2000\n\n"
            last = -1
            while not self.stopping():
                version, data = payload(last)
                if version != last and data:
                    last = version
                    yield b"event: update\ndata: " + data + b"\n\n"
                else:
                    yield b": keep-alive\n\n"
                await self.wait(5.0)
        finally:
            if name is None:
                self.lists -= 1
            else:
                self.pages[name] -= 1


class _Headers:
    """Adds the security headers to every response."""

    def __init__(self, app: Callable[[Scope, Receive, Send], Awaitable[None]]) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                names = {k.lower() for k, _ in message.get("headers", [])}
                message["headers"] = [*message.get("headers", []),
                                      *[(k, v) for k, v in _HEADERS if k not in names]]
            await send(message)

        await self.app(scope, receive, with_headers)


def create_app(root: str, *, host: str = "127.0.0.1", poll_s: float = 0.5,
               duty: float = DUTY, report_s: float = 10.0,
               stopping: Callable[[], bool] = lambda: False) -> Any:
    """The ASGI application serving the stores under ``root``.

    Parameters
    ----------
    root
        PATH: a store or a folder of stores.
    host
        The address it will listen on: on a loopback address, requests must name it.
    poll_s, duty, report_s
        See :class:`~.watch.CampaignWatch`.
    stopping
        Whether the server is shutting down (the event streams then end, so that it stops
        at once).
    """
    from starlette.applications import Starlette
    from starlette.middleware import Middleware
    from starlette.middleware.trustedhost import TrustedHostMiddleware
    from starlette.requests import Request
    from starlette.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
    from starlette.routing import Route

    hub = Hub(root, poll_s=poll_s, duty=duty, report_s=report_s, stopping=stopping)
    not_found = "<!DOCTYPE html><title>not found</title><p>No such campaign store here.</p>"

    def missing() -> Response:
        return HTMLResponse(not_found, status_code=404)

    async def index(request: Request) -> Response:
        await asyncio.to_thread(_list_once, hub)
        return HTMLResponse(pages.index_page(str(root), hub.rows(), hub.catalog.skipped))

    async def campaigns(request: Request) -> Response:
        await asyncio.to_thread(_list_once, hub)
        return JSONResponse({"campaigns": hub.rows()})

    async def script(request: Request) -> Response:
        return Response(pages.SCRIPT, media_type="text/javascript")

    async def page(request: Request) -> Response:
        name = request.path_params["name"]
        watch = await asyncio.to_thread(hub.prepare, name)
        if watch is None:
            return missing()
        return Response(watch.page(lambda: pages.campaign_page(
            name, str(watch.row.get("name") or name), watch.sections, watch.report,
            watch.version)), media_type="text/html; charset=utf-8")

    async def report(request: Request) -> Response:
        name = request.path_params["name"]
        watch = hub.watch(name)
        if watch is not None and watch.report[0] == 0:  # asked for before its page
            watch = await asyncio.to_thread(hub.prepare, name)
        if watch is None:
            return missing()
        return Response(watch.report_bytes(), media_type="text/html; charset=utf-8")

    async def state(request: Request) -> Response:
        watch = hub.watch(request.path_params["name"])
        if watch is None:
            return JSONResponse({"error": "no such campaign store"}, status_code=404)
        return JSONResponse({**watch.row, "version": watch.version,
                             "stats": watch.stats.to_dict()})

    def sse(body: AsyncIterator[bytes]) -> Response:
        return StreamingResponse(body, media_type="text/event-stream",
                                 headers={"X-Accel-Buffering": "no"})

    async def list_events(request: Request) -> Response:
        await asyncio.to_thread(_list_once, hub)
        return sse(hub.stream(lambda last: hub._index, None))

    async def page_events(request: Request) -> Response:
        name = request.path_params["name"]
        watch = await asyncio.to_thread(hub.prepare, name)
        if watch is None:
            return missing()
        return sse(hub.stream(watch.payload, name))

    @contextlib.asynccontextmanager
    async def lifespan(app: Any) -> AsyncIterator[None]:
        task = asyncio.create_task(hub.run())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            await asyncio.to_thread(hub.close)  # a read still running in its thread ends first

    routes = [
        Route("/", index, methods=["GET"]),
        Route("/live.js", script, methods=["GET"]),
        Route("/events", list_events, methods=["GET"]),
        Route("/api/campaigns", campaigns, methods=["GET"]),
        Route("/events/c/{name:path}", page_events, methods=["GET"]),
        Route("/api/c/{name:path}/report", report, methods=["GET"]),
        Route("/api/c/{name:path}", state, methods=["GET"]),
        Route("/c/{name:path}", page, methods=["GET"]),
    ]
    from taguchi_tune.serve.server import is_loopback

    allowed = [*LOOPBACK_HOSTS, host] if is_loopback(host) else ["*"]
    app = Starlette(routes=routes, lifespan=lifespan,
                    middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=allowed)])
    app.state.hub = hub
    return _Headers(app)


def _list_once(hub: Hub) -> None:
    # A campaign list seen for the first time: every store's row read once.
    with hub._work:
        for name in list(hub.catalog.entries()):
            watch = hub.watch(name)
            if watch is not None and not watch.row.get("status"):
                watch.refresh(sections=False)
        hub._build_index()
