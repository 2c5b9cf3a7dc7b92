"""HTML for every page crashval writes: one skeleton (templates/page.html, jinja2) shared
by the report, the methods page and the sweep page, and the pieces inside it.

Pages are self-contained: the figures are embedded (and written beside the page as PNG
files), the styles inline, nothing is fetched from a network.

Every text on a page may come from an input (a scenario's name, a received results.json,
a test's title, an engine's error), so the pieces here escape by default: a str is text,
and only an `Html` (markup crashval wrote, its arguments filled in escaped by
`Html(template).format(...)`) is put on the page as it is. Concatenating or joining an
`Html` with a str escapes the str (markupsafe's rules), so text cannot become markup on
the way to the page either.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable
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


class Html(Markup):
    """Markup crashval wrote. Escapes with html.escape's entities (&quot;, &#x27;), as the
    pages always have, rather than markupsafe's (&#34;, &#39;): the same page, byte for
    byte, for the same input."""

    __slots__ = ()

    @classmethod
    def escape(cls, s: Any) -> Html:
        if hasattr(s, "__html__"):
            return cls(s.__html__())
        return cls(html.escape(str(s)))


def escape(text: Any) -> Html:
    """`text` as text on a page (an Html is kept as it is)."""
    return Html.escape(text)


def join(parts: Iterable[Any]) -> Html:
    """The parts one after another, each str escaped."""
    return Html("").join(parts)


def page(title: str, sections: list[tuple[str, str, Any]], lead: Any = "", heading: str = "",
         nav: bool = False) -> str:
    """A whole page: `heading` (default `title`) and `lead`, then each section (id, title,
    body; a section without a title is shown without a heading), with a link to each
    titled one when `nav`. Titles are text; `lead` and the bodies are text too unless Html."""
    return _ENV.get_template("page.html").render(
        title=title, heading=heading, css=Markup(CSS), lead=escape(lead),  # CSS: this module's constant
        nav=[(i, t) for i, t, _ in sections if t and i] if nav else [],
        sections=[(i, t, escape(h)) for i, t, h in sections])


def html_table(header: list[str], rows: list[list[Any]], numeric_from: int = 1) -> Html:
    """A table of text cells (an Html cell is kept as markup); a cell given as (cell, css
    class) gets that class. A table wider than the page (a run a column, six runs and more)
    scrolls in its own box."""
    out = [Html("<div class='scroll'><table><tr>") + join(Html("<th>{}</th>").format(h) for h in header)
           + Html("</tr>")]
    for row in rows:
        cells = []
        for i, cell in enumerate(row):
            text, cls = cell if isinstance(cell, tuple) else (cell, "num" if i >= numeric_from else "")
            cells.append(Html('<td class="{}">{}</td>').format(cls, text) if cls else Html("<td>{}</td>").format(text))
        out.append(Html("<tr>") + join(cells) + Html("</tr>"))
    return Html("\n").join(out + [Html("</table></div>")])


def figure_html(path: Path, caption: Any) -> Html:
    """A PNG embedded in the page (so the page stands alone), captioned, linked to its file."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    name = Path(path).name
    return Html("<figure><img src='data:image/png;base64,{}' alt='{}'><figcaption>{} <a href='{}'>{}</a>"
                "</figcaption></figure>").format(data, name, caption, name, name)


def bullets(items: Iterable[Any]) -> Html:
    """An HTML list of the items (text, or Html)."""
    return Html("<ul>") + join(Html("<li>{}</li>").format(i) for i in items) + Html("</ul>")
