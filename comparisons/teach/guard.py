"""What a request to the teaching page must be before anything runs: the address it was
started on (bind_address), a Host naming this server (answers_for: DNS rebinding cannot
pass), no other site's Origin or Sec-Fetch-Site (refused), a JSON object of controls
(controls); and what of a request may reach the terminal (printable, note)."""

from __future__ import annotations

import ipaddress
import json
import re
import sys
from email.message import Message

from crashval.reference import ModelError

HOST = "127.0.0.1"
PORT = 8765  # the default port


def printable(text: str, limit: int = 200) -> str:
    """`text` as one line of printable ASCII, cut to `limit`: anything else (a hostile request's
    escape sequences, CR/LF, bidi overrides, a lone surrogate) written as \\xNN / \\uNNNN, so the
    terminal acts on none of it and no stderr encoding can refuse it."""
    shown = "".join(c if " " <= c <= "~" else f"\\x{ord(c):02x}" if ord(c) < 0x100 else f"\\u{ord(c):04x}"
                    if ord(c) < 0x10000 else f"\\U{ord(c):08x}" for c in text)
    return shown if len(shown) <= limit else shown[:limit] + "..."


def note(text: str) -> None:
    """One line on stderr (the teach terminal), whatever a client put in `text`."""
    sys.stderr.write(printable(text, 300) + "\n")  # one write: lines from two threads never meet on one
    sys.stderr.flush()


def bind_address(host: str) -> str:
    """The address `--host` names: an IP address, or localhost (127.0.0.1). Anything else is
    a ModelError naming --host: '' would bind every interface (0.0.0.0), and a name could
    resolve to an address the user never meant."""
    if isinstance(host, str) and host.lower() == "localhost":
        return HOST
    try:
        if not isinstance(host, str):
            raise ValueError(host)
        return str(ipaddress.ip_address(host))
    except ValueError:
        raise ModelError("--host", f"{host!r} is not an address; allowed: an IP address of this machine or "
                         "localhost") from None


_PORT = re.compile(r"[0-9]{1,5}")
_NAME = re.compile(r"[a-z0-9.-]{1,253}")


def authority(text: str) -> tuple[str, int] | None:
    """(host, port) of a Host header or of an origin without its "http://" (port 80 if none
    is given): an IP address in its canonical form, or a lower-case name; None if `text` is
    neither (a path, a bare IPv6 address, junk)."""
    if text.startswith("["):
        inside, bracket, rest = text[1:].partition("]")
        try:
            host = str(ipaddress.IPv6Address(inside)) if bracket else None
        except ValueError:
            host = None
    else:
        host, colon, port = text.partition(":")
        rest = colon + port
        try:
            host = str(ipaddress.IPv4Address(host))
        except ValueError:
            host = host.lower() if _NAME.fullmatch(host.lower()) else None
    if host is None:
        return None
    if rest == "":
        return host, 80
    if rest.startswith(":") and _PORT.fullmatch(rest[1:]):
        return host, int(rest[1:])
    return None


def controls(body: bytes) -> dict[str, str]:
    """The page's controls from a run's JSON body (an object of strings or numbers), as the
    strings lesson.parse reads; ModelError("body") for anything else."""
    allowed = 'allowed: a JSON object of the controls, e.g. {"step": "1e-5", "method": "newmark"}'
    try:
        data = json.loads(body)
    except (ValueError, RecursionError):  # not UTF-8, not JSON, nested past the parser's depth
        raise ModelError("body", f"not JSON; {allowed}") from None
    if not isinstance(data, dict):
        raise ModelError("body", f"a JSON {type(data).__name__}; {allowed}")
    out = {}
    for key, value in data.items():
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ModelError(printable(key, 40), f"{json.dumps(value)[:40]}: allowed a string or a number")
        out[key] = value if isinstance(value, str) else str(value)
    return out


def answers_for(bound: str, port: int, where: tuple[str, int] | None) -> bool:
    """Whether a request's Host (authority()) is the server bound to `bound`:`port`: its
    address and port, or, bound to loopback, localhost and any loopback address; bound to
    every interface, any IP address. Never another name: that is how a DNS-rebinding page
    reaches it."""
    if where is None or where[1] != port:
        return False
    address = ipaddress.ip_address(bound)
    if where[0] == "localhost":
        return address.is_loopback or address.is_unspecified
    try:
        asked = ipaddress.ip_address(where[0])
    except ValueError:
        return False
    return address.is_unspecified or asked == address or (address.is_loopback and asked.is_loopback)


def refused(headers: Message, bound: str, port: int) -> tuple[int, str] | None:
    """(status, reason) for a request the server must not answer, by its headers; None to answer."""
    hosts = headers.get_all("Host") or []
    where = authority(hosts[0]) if len(hosts) == 1 else None
    if not answers_for(bound, port, where):
        return 421, "misdirected request: this server answers only for its own address"
    origins = headers.get_all("Origin") or []
    if origins and (len(origins) > 1 or not origins[0].startswith("http://")
                    or authority(origins[0].removeprefix("http://")) != where):
        return 403, "forbidden: a request from another site (Origin)"
    if headers.get("Sec-Fetch-Site", "same-origin") not in ("same-origin", "none"):
        return 403, "forbidden: a request from another site (Sec-Fetch-Site)"
    return None
