"""The live view's two pages (the campaign list, one campaign) and its one script.

The pages use the report's stylesheet (:data:`taguchi_tune.report.html.CSS`) and the same
rule for what they may load: nothing from the network, no inline script. The script is served
by the server itself (``/live.js``) and the Content-Security-Policy allows only it and
connections back to the server (the event stream and the report part), so markup that escaped
escaping could still not run. Every value placed here is :func:`html.escape`d.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape
from typing import Any
from urllib.parse import quote

from taguchi_tune import __version__
from taguchi_tune.report._format import duration
from taguchi_tune.report.html import CSS
from taguchi_tune.serve.views import left_text, progress_text, visible

__all__ = ["CSP", "CSP_HEADER", "SCRIPT", "campaign_list", "campaign_page", "index_page",
           "store_url"]

#: Only the server's own script and event stream; styles inline, images as data: URLs.
CSP = ("default-src 'none'; script-src 'self'; connect-src 'self'; style-src 'unsafe-inline'; "
       "img-src data:; base-uri 'none'; form-action 'none'")
#: The same in the response header, where a browser also honours ``frame-ancestors``.
CSP_HEADER = f"{CSP}; frame-ancestors 'none'"

_LIVE_CSS = """
header.live { display: flex; gap: 16px; align-items: baseline; color: var(--muted); }
header.live a { color: var(--accent); }
.conn { font-size: 12px; padding: 1px 8px; border-radius: 9px; background: var(--head); }
.conn.live { background: #dff3e3; } .conn.lost { background: var(--warn); }
dl.facts { display: flex; flex-wrap: wrap; gap: 4px 22px; margin: 8px 0; }
dl.facts div { min-width: 110px; } dl.facts dt { color: var(--muted); font-size: 12px; }
dl.facts dd { margin: 0; font-weight: 600; }
.bar { height: 8px; background: var(--head); border-radius: 4px; overflow: hidden;
       max-width: 900px; }
.bar span { display: block; height: 100%; background: var(--accent); }
section.report { border-top: 3px double var(--line); margin-top: 28px; }
p.muted, footer { color: var(--muted); }
"""

#: Applies each server-sent update in place (no reload) and fetches the report part when it
#: changed. Nothing here builds markup: the server escaped every fragment it sends.
SCRIPT = """(function () {
  "use strict";
  var body = document.body;
  var conn = document.getElementById("conn");
  var shown = body.getAttribute("data-report-version");
  function fetchReport(version) {
    var url = body.getAttribute("data-report") + "?v=" + encodeURIComponent(version);
    fetch(url, {cache: "no-store"}).then(function (r) {
      if (!r.ok) { throw new Error("HTTP " + r.status); }
      return r.text();
    }).then(function (html) {
      var el = document.getElementById("report");
      el.innerHTML = html;
      el.setAttribute("data-version", version);
    }).catch(function () { shown = null; });
  }
  function apply(doc) {
    var sections = doc.sections || {};
    Object.keys(sections).forEach(function (id) {
      var el = document.getElementById(id);
      if (el) { el.innerHTML = sections[id]; }
    });
    body.setAttribute("data-version", String(doc.version));
    if (body.hasAttribute("data-report") && String(doc.report) !== shown) {
      shown = String(doc.report);
      fetchReport(shown);
    }
  }
  var source = new EventSource(body.getAttribute("data-events"));
  source.addEventListener("update", function (ev) {
    apply(JSON.parse(ev.data));
    conn.textContent = "live";
    conn.className = "conn live";
  });
  source.addEventListener("error", function () {
    conn.textContent = "reconnecting";
    conn.className = "conn lost";
  });
}());
"""


def store_url(name: str) -> str:
    """The campaign page of a store (its name percent-encoded, slashes kept)."""
    return "/c/" + quote(name, safe="/")


def _page(title: str, body_attrs: Mapping[str, str], body: str) -> str:
    attrs = "".join(f' {k}="{escape(v)}"' for k, v in body_attrs.items())
    return visible(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">\n'
        f"<title>{escape(title)}</title>\n<style>{CSS}{_LIVE_CSS}</style>\n"
        '<script src="/live.js" defer></script>\n</head>\n'
        f"<body{attrs}>\n{body}\n<footer>taguchi-tune {escape(__version__)} live view "
        '(read-only) <span id="live-updated"></span></footer>\n</body>\n</html>\n')


def campaign_list(rows: Sequence[Mapping[str, Any]], skipped: int = 0) -> str:
    """The table of campaigns (one row per store found under PATH), each linked to its page."""
    if not rows:
        return "<p>No campaign store (*.sqlite) found here yet; new ones appear by themselves.</p>"
    head = "".join(f"<th>{h}</th>" for h in ("campaign", "store", "backend", "status",
                                             "progress", "elapsed", "time left"))
    body = []
    for r in rows:
        cells = [escape(r.get("name") or "\u2014"),
                 f'<a href="{escape(store_url(r["store"]))}">{escape(r["store"])}</a>',
                 escape(r.get("backend") or "\u2014"), escape(_status(r)),
                 escape(progress_text(r) if r.get("status") else ""),
                 escape(duration(r.get("elapsed_s"))), escape(left_text(r))]
        body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    html = (f'<div class="scroll"><table class="campaigns"><caption>{len(rows)} campaign '
            f"stores</caption><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody>"
            "</table></div>")
    if skipped:
        html += (f'<p class="muted">{skipped} link(s) pointing outside the served folder, or '
                 "stores beyond the listed ones, are not shown.</p>")
    return visible(html)


def _status(row: Mapping[str, Any]) -> str:
    status = str(row.get("status") or "")
    if row.get("notice"):
        status += f" ({str(row['notice']).split(':', 1)[0]})"
    if row.get("error"):
        status += f": {row['error']}"
    elif row.get("damage"):
        status += f" (damaged: {'; '.join(row['damage'])})"
    return status


def index_page(root: str, rows: Sequence[Mapping[str, Any]], skipped: int = 0) -> str:
    """The campaign list page (updated by the index event stream)."""
    body = (f'<header class="live"><span id="conn" class="conn">connecting</span>'
            f"<span>serving {escape(root)}</span></header>\n"
            "<h1>Tuning campaigns</h1>\n"
            f'<div id="campaigns">{campaign_list(rows, skipped)}</div>')
    return _page("taguchi-tune: campaigns", {"data-events": "/events"}, body)


def campaign_page(name: str, title: str, sections: Mapping[str, str], report: tuple[int, str],
                  version: int) -> str:
    """One campaign's live page: its live sections, then its report."""
    url = store_url(name)

    def part(ident: str) -> str:
        return f'<div id="{ident}">{sections.get(ident, "")}</div>'

    body = "\n".join([
        f'<header class="live"><a href="/">all campaigns</a>'
        f'<span id="conn" class="conn">connecting</span>'
        f"<span>store {escape(name)}</span></header>",
        f"<h1>Live: {escape(title)}</h1>",
        part("live-store"), part("live-head"), part("live-notices"),
        '<h2 id="live-stage-list">Stages</h2>', part("live-stages"),
        '<h2 id="live-sn-history">S/N per axis against experiments</h2>', part("live-sn"),
        part("live-twin"), part("live-twin-sn"),
        '<h2 id="live-latest-run">Latest experiment</h2>', part("live-latest"),
        part("live-traces"),
        '<h2 id="live-trips">Trips and failures</h2>', part("live-problems"),
        '<section class="report"><p class="muted">The campaign report, as '
        "<code>taguchi-tune report</code> writes it, redrawn as stages conclude:</p>"
        f'<div id="report" data-version="{report[0]}">{report[1]}</div></section>',
    ])
    attrs = {"data-events": f"/events{url}", "data-report": f"/api{url}/report",
             "data-report-version": str(report[0]), "data-version": str(version)}
    return _page(f"Live: {title}", attrs, body)
