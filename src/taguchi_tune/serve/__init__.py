"""``taguchi-tune serve``: running campaigns, live in the browser (docs/report.md, "Live view").

PATH is a store or a folder of stores. One page lists the campaigns (name, backend, status,
progress, elapsed, time left); one page per campaign shows its stages, S/N history, latest
traces, trips and failures, updating as results land (server-sent events, no reload), and
below them the campaign's report, made by the report's own code. The server only reads:
each look at a store is one brief read-only open (the store's reader protocol,
docs/store.md), so a campaign run from the command line or from Python, and its ``resume`` by
another process, never wait for it.

Modules: :mod:`.catalog` (which stores may be shown), :mod:`.reading` (one look at a store),
:mod:`.watch` (when to look again; the pages' data built once per change), :mod:`.views` and
:mod:`.figures` (the sections), :mod:`.pages` (the HTML shells and the script), :mod:`.app`
(the Starlette application), :mod:`.server` (uvicorn on a socket).
"""

from taguchi_tune.serve.app import create_app
from taguchi_tune.serve.server import DEFAULT_PORT, listen, serve

__all__ = ["DEFAULT_PORT", "create_app", "listen", "serve"]
