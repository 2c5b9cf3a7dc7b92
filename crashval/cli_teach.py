"""The `crashval teach` command: serve the live teaching page (crashval.teach).

    crashval teach [SCENARIO.toml | --preset NAME] [--port PORT] [--host HOST] [--no-browser]

Binds to 127.0.0.1 unless --host says otherwise (an IP address or localhost; bound beyond
loopback it warns on stderr); it answers its own page only (comparisons.teach: what it
refuses). Ctrl-C stops it (exit 130, like every command's Ctrl-C, one line). A port in use,
a --host that is not an address or an address not of this machine: one line, exit 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import crashval
from crashval.comparisons.teach import HOST, PORT


def add(command: Callable[..., argparse.ArgumentParser]) -> None:
    c = command("teach", "serve a local page whose sliders rerun the model (step, method, engine, stiffness, "
                         "damping, speed, wall law)", "not used: the page writes nothing")
    c.add_argument("--port", type=int, default=PORT, help=f"port to listen on (default {PORT}; 0 picks a free one)")
    c.add_argument("--host", default=HOST, help=f"IP address to listen on, or localhost (default {HOST}: this machine "
                                                "only; 0.0.0.0 is every interface: any machine can run it)")
    c.add_argument("--no-browser", action="store_true", help="do not open a browser on the page")


def commands(model: Callable, progress: Callable) -> dict[str, Callable[[argparse.Namespace, str], int]]:
    def cmd_teach(args: argparse.Namespace, command: str) -> int:
        from crashval.comparisons.api import teach

        chosen: crashval.Model = model(args)
        teach(chosen, args.host, args.port, not args.no_browser, progress)
        return 0
    return {"teach": cmd_teach}
