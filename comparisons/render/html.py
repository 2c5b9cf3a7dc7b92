"""HTML for every page crashval writes: one skeleton (templates/page.html, jinja2) shared
by the report, the methods page and the sweep page, and the pieces inside it.

Pages are self-contained: the figures are embedded (and written beside the page as PNG
files), the styles inline, nothing is fetched from a network.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from jinja2 import Environment, FileSystemLoader
from markupsafe import Markup

CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 0 auto;
       max-width: 1240px; padding: 1em 1.5em 3em; color: #1d1d1f; line-height: 1.45; }
h1 { margin-bottom: 0.2em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.88em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.verdict { padding: 0.6em 1em; border-radius: 6px; font-weight: 600; }
.pass { background: #e3f6e5; color: #175c24; } .fail { background: #fde4e1; color: #8a1c10; }
.ok0 { background: #d7f2db; } .ok1 { background: #eef7d6; } .ok2 { background: #fdf1cf; }
.bad { background: #f9c9c2; font-weight: 600; } .in { background: #d7f2db; } .out { background: #f9c9c2; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; } pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; }
.small { font-size: 0.85em; color: #555; } .scroll { overflow-x: auto; }
"""

_ENV = Environment(loader=FileSystemLoader(Path(__file__).parent / "templates"), autoescape=True,
                   keep_trailing_newline=True)


def escape(text: Any) -> str:
    return html.escape(str(text))


def page(title: str, sections: list[tuple[str, str, str]], lead: str = "", heading: str = "",
         nav: bool = False) -> str:
    """A whole page: `heading` (default `title`) and `lead` (HTML), then each section (id,
    title, HTML; a section without a title is shown without a heading), with a link to
    each titled one when `nav`."""
    return _ENV.get_template("page.html").render(
        title=title, heading=heading, css=Markup(CSS), lead=Markup(lead),
        nav=[(i, t) for i, t, _ in sections if t and i] if nav else [],
        sections=[(i, t, Markup(h)) for i, t, h in sections])


def html_table(header: list[str], rows: list[list[Any]], numeric_from: int = 1) -> str:
    """Rows of already-escaped HTML cells; a cell given as (html, css class) gets that class.
    A table wider than the page (a run a column, six runs and more) scrolls in its own box."""
    out = ["<div class='scroll'><table><tr>" + "".join(f"<th>{escape(h)}</th>" for h in header) + "</tr>"]
    for row in rows:
        cells = []
        for i, cell in enumerate(row):
            text, cls = cell if isinstance(cell, tuple) else (cell, "num" if i >= numeric_from else "")
            cells.append(f'<td class="{cls}">{text}</td>' if cls else f"<td>{text}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    return "\n".join(out + ["</table></div>"])


def figure_html(path: Path, caption: str) -> str:
    """A PNG embedded in the page (so the page stands alone), captioned, linked to its file."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    name = Path(path).name
    return (f"<figure><img src='data:image/png;base64,{data}' alt='{escape(name)}'>"
            f"<figcaption>{escape(caption)} <a href='{escape(name)}'>{escape(name)}</a></figcaption></figure>")


def bullets(items: list[str]) -> str:
    """An HTML list of already-escaped items."""
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"

