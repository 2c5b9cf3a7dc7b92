"""`crashval teach`: a local page whose controls rerun the model as they move.

A static page (jinja2) talking to a small JSON endpoint on Python's standard http.server:
GET /api/run?step=...&method=...&engine=... answers with lesson.lesson's JSON, and the page
puts it in place (the six figures are Bokeh figures whose sources it replaces; BokehJS is
served from Bokeh's own package, so nothing is fetched from the network). Why not marimo or
Panel: the reference runs the seed in milliseconds, so one request a change is all the page
needs, and a plain endpoint keeps every run in crashval's own API, testable without a
browser. It binds to 127.0.0.1 unless told otherwise; one run at a time (a lock), the page
keeps only the answer to its latest request.
"""

from __future__ import annotations

import json
import math
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from crashval.reference import DEFINITIONS, Model, ModelError
from crashval.reference.contact import LAWS

from . import lesson, plots

TEMPLATES = Path(__file__).parent / "templates"
HOST = "127.0.0.1"
PORT = 8765


def _plain(value: Any) -> Any:
    """JSON without NaN or infinities (not JSON): those become null."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


class TeachServer:
    """The page's server for `model`; serve() until stop(). port 0 picks a free one."""

    def __init__(self, model: Model, host: str = HOST, port: int = PORT):
        self.model = model
        self.lock = threading.Lock()
        self.httpd = ThreadingHTTPServer((host, port), self._handler())  # first: a port in use fails at once
        self.httpd.daemon_threads = True
        try:
            first = lesson.lesson(model, lesson.parse({}, model))
            columns = first.get("columns") or lesson.columns(model, *_still(model))
            self.layout = json.dumps(plots.layout(model, columns))
            self.page = self._render()
        except BaseException:
            self.httpd.server_close()
            raise

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host}:{port}/"

    def _render(self) -> str:
        import jinja2

        env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), autoescape=True)
        m = self.model
        top = min(lesson.STEP_RANGE[1], m.duration / 4)
        return env.get_template("teach.html").render(
            name=m.name, description=m.description or m.name, step=f"{m.step:g}",
            step_log=(math.log10(lesson.STEP_RANGE[0]), math.log10(top), math.log10(m.step)),
            methods=lesson.methods(), method="semi-implicit-euler", runs=lesson.runs(), laws=list(LAWS),
            law=m.wall_law, speed=m.speed, speed_range=lesson.SPEED_RANGE,
            units={k: DEFINITIONS[k][0] for k in lesson.SHOWN})

    def answer(self, query: dict[str, str]) -> tuple[int, dict[str, Any]]:
        """(HTTP status, JSON) of one change: 400 with the field and its range for bad input."""
        try:
            controls = lesson.parse(query, self.model)
            with self.lock:
                return 200, _plain(lesson.lesson(self.model, controls))
        except ModelError as exc:
            return 400, {"status": "bad", "message": str(exc)}
        except Exception as exc:  # noqa: BLE001 (the page's boundary: a run that fails is said, the server goes on)
            return 500, {"status": "failed", "message": f"the run failed: {type(exc).__name__}: {exc}"}

    def _handler(self):
        server = self
        static = plots.static_folder() / "js"

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # no line a request on the terminal
                pass

            def _send(self, code: int, body: bytes, kind: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                url = urlsplit(self.path)
                if url.path == "/":
                    return self._send(200, server.page.encode(), "text/html; charset=utf-8")
                if url.path == "/api/layout":
                    return self._send(200, server.layout.encode(), "application/json")
                if url.path == "/api/run":
                    code, data = server.answer({k: v[-1] for k, v in parse_qs(url.query).items()})
                    return self._send(code, json.dumps(data).encode(), "application/json")
                name = url.path.removeprefix("/static/js/")
                if name != url.path and name in {p.name for p in static.glob("*.js")}:
                    return self._send(200, (static / name).read_bytes(), "text/javascript")
                return self._send(404, b"not found", "text/plain")

        return Handler

    def serve(self) -> None:
        """Answer requests until stop() (or Ctrl-C in the caller)."""
        self.httpd.serve_forever(poll_interval=0.2)

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def _still(model: Model):
    """A trajectory at rest at the scenario's start, for the figures' first columns when the
    scenario's own run does not give any."""
    import dataclasses

    import numpy as np

    from crashval.reference import Trajectory, energies

    t = np.array([0.0, model.duration])
    x = np.tile(model.x0, (2, 1))
    traj = Trajectory(t=t, x=x, v=np.zeros_like(x), a=np.zeros_like(x), wall_force=np.zeros(2), engine="reference")
    still = dataclasses.replace(model, step=model.duration)
    return traj, energies(still, traj)
