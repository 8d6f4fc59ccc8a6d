"""A self-contained HTML page: inline CSS, figures as data: URIs, no scripts,
no external requests. Readable on a laptop screen, printable (A4): tables
wrap inside the page width, figures never split, provenance collapsed."""
from __future__ import annotations

import math
from html import escape

CSS = """
:root { --fg:#1d1d1f; --muted:#5f6368; --rule:#d0d4d9; --bg2:#f5f7fa; --bad:#a3261b; }
* { box-sizing: border-box; }
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       color: var(--fg); max-width: 1180px; margin: 0 auto; padding: 1.5rem 1.5rem 4rem; }
h1 { font-size: 1.6rem; margin: 0 0 .3rem; }
h2 { font-size: 1.25rem; border-bottom: 1px solid var(--rule); padding-bottom: .2rem; margin-top: 2.2rem; }
h3 { font-size: 1.05rem; margin: 1.4rem 0 .4rem; }
p.meta, .muted { color: var(--muted); font-size: .9rem; }
.small { font-size: .78rem; color: var(--muted); }
nav ol { columns: 2; font-size: .92rem; }
figure { margin: 1rem 0; break-inside: avoid; page-break-inside: avoid; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--rule); }
figcaption { font-size: .88rem; color: var(--muted); margin-top: .3rem; }
.figs { display: grid; grid-template-columns: repeat(auto-fit, minmax(460px, 1fr)); gap: 1rem; }
.figs figure.wide { grid-column: 1 / -1; }
figure.wide img { display: block; margin: 0 auto; }
table { border-collapse: collapse; font-size: .84rem; margin: .6rem 0 1rem; max-width: 100%; }
table.wide { width: 100%; table-layout: auto; }
th, td { border: 1px solid var(--rule); padding: .25rem .45rem; text-align: left; vertical-align: top;
         overflow-wrap: break-word; }
td.warn { width: 26%; font-size: .76rem; color: var(--muted); }
td.def { width: 34%; font-size: .8rem; }
th { background: var(--bg2); }
td.num { text-align: right; font-variant-numeric: tabular-nums; overflow-wrap: normal; }
thead { display: table-header-group; }
tr { break-inside: avoid; page-break-inside: avoid; }
.note { background: #fff8e1; border-left: 4px solid #f0b400; padding: .4rem .7rem; margin: .5rem 0; font-size: .9rem; }
.verdict { border: 2px solid #3c6e9f; background: #f3f7fb; padding: .4rem 1rem .6rem; margin: .8rem 0 1.2rem; }
.verdict h3 { margin-top: .4rem; }
.verdict li { margin: .25rem 0; }
.flag-bad { color: var(--bad); font-weight: 600; }
td code { word-break: break-all; font-size: .75rem; }
span.path { word-break: break-all; }
code, pre { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: .82rem; }
pre { background: var(--bg2); padding: .6rem; overflow-x: auto; white-space: pre-wrap; word-break: break-all; }
details { margin: .4rem 0; }
details > summary { cursor: pointer; color: #3c6e9f; }
@media print {
  body { max-width: none; padding: 0; font-size: 10pt; }
  nav { display: none; }
  h2 { break-after: avoid; page-break-after: avoid; break-before: auto; }
  h3 { break-after: avoid; page-break-after: avoid; }
  .figs { display: block; }
  figure img { max-height: 230mm; width: auto; max-width: 100%; }
  figure:not(.wide) img { max-width: 72%; }
  table { font-size: 8pt; }
  .verdict { break-inside: avoid; }
  details > summary { color: var(--muted); }
  details > summary::after { content: " (collapsed in the HTML page; open it there)"; }
  a { color: inherit; text-decoration: none; }
}
@page { size: A4; margin: 14mm; }
"""


def fmt_num(v, digits: int = 4) -> str:
    """A number for a table cell ('—' for a missing one)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}g}"


def fmt_pm(value, stderr) -> str:
    """``value ± stderr``, stderr to 2 significant digits and the value to the
    same decimal place (``0.5921 ± 0.0012``); value alone when stderr is
    unknown."""
    if value is None or not math.isfinite(value):
        return "—"
    if stderr is None or not math.isfinite(stderr) or stderr <= 0:
        return f"{value:.4g} ± ?"
    decimals = max(0, 1 - int(math.floor(math.log10(stderr))))
    return f"{value:.{decimals}f} ± {stderr:.{decimals}f}"


def table(header: list[str], rows: list[list], num_cols: set[int] | None = None, cls: str = "",
          col_class: dict[int, str] | None = None) -> str:
    """An HTML table; cells are escaped text unless given as ``Raw``.
    ``num_cols``: right-aligned numeric columns; ``col_class``: a CSS class per column."""
    num_cols = num_cols or set()
    col_class = dict(col_class or {})
    for j in num_cols:
        col_class[j] = (col_class.get(j, "") + " num").strip()
    out = [f'<table class="{cls}"><thead><tr>']
    out += [f"<th>{escape(h)}</th>" for h in header]
    out.append("</tr></thead><tbody>")
    for r in rows:
        out.append("<tr>")
        for j, c in enumerate(r):
            td = f'<td class="{col_class[j]}">' if j in col_class else "<td>"
            out.append(td + (c.html if isinstance(c, Raw) else escape(str(c))) + "</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


class Raw:
    """Trusted HTML (built by this module), not escaped again."""

    def __init__(self, html: str):
        self.html = html


def figure(b64png: str, name: str, caption: str, wide: bool = False) -> str:
    cls = ' class="wide"' if wide else ""
    return (f'<figure id="fig-{escape(name)}"{cls}><img alt="{escape(caption)}" '
            f'src="data:image/png;base64,{b64png}">'
            f"<figcaption>{escape(caption)} <span class=\"muted\">(figures/{escape(name)}.png, .pdf)</span>"
            "</figcaption></figure>")


def note(text: str) -> str:
    return f'<p class="note">{escape(text)}</p>'


def page(title: str, meta: str, sections: list[tuple[str, str, str]]) -> str:
    """The whole page. ``sections``: (anchor, heading, body html)."""
    nav = "".join(f'<li><a href="#{a}">{escape(h)}</a></li>' for a, h, _ in sections)
    body = "".join(f'<section id="{a}"><h2>{escape(h)}</h2>{b}</section>' for a, h, b in sections)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{escape(title)}</title><style>{CSS}</style></head><body>"
            f"<header><h1>{escape(title)}</h1><p class=\"meta\">{escape(meta)}</p></header>"
            f"<nav><ol>{nav}</ol></nav>{body}</body></html>\n")
