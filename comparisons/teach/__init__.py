"""`crashval teach`: a local page whose controls rerun the model as they move.

A static page (jinja2) talking to a small JSON endpoint on Python's standard http.server:
POST /api/run with the controls as a JSON object answers with lesson.lesson's JSON, and the
page puts it in place (the six figures are Bokeh figures whose sources it replaces; BokehJS is
served from Bokeh's own package, so nothing is fetched from the network). Why not marimo or
Panel: the reference runs the seed in milliseconds, so one request a change is all the page
needs, and a plain endpoint keeps every run in crashval's own API, testable without a
browser. It binds to 127.0.0.1 unless told otherwise; one run at a time (a lock), the page
keeps only the answer to its latest request.

The page runs whatever it is sent, so it answers its own page only. Any other web page the
browser has open can send requests to 127.0.0.1, and a name the attacker's DNS points at
127.0.0.1 (DNS rebinding) even lets that page read the answers. Hence: a Host that is not
this server's address is refused (421: a rebound name cannot pass), as is an Origin of another
site or a Sec-Fetch-Site other than same-origin / none (403), and a run must be a POST of
application/json, which an <img>, a <form> or a cross-site fetch without a preflight cannot
send (no preflight is ever granted: no Access-Control-Allow-Origin).
"""

from .guard import HOST, PORT, authority, bind_address, printable

__all__ = ["HOST", "PORT", "TEMPLATES", "TeachServer", "authority", "bind_address", "printable"]


def __getattr__(name: str):
    """The server (and the lesson's figures and engines it imports) on first use: the
    command's parser needs only HOST and PORT."""
    if name in ("TEMPLATES", "TeachServer"):
        from . import server

        return getattr(server, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
