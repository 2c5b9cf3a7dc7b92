"""`crashval teach` against hostile clients: another site's page (DNS rebinding, cross-origin
requests, simple requests that need no preflight), clients that leave mid-answer or send
control characters, a --host that is not an address, Ctrl-C while connections are open.

Each run the server makes is counted (its answer() wrapped), so a refusal is shown to run
nothing, not only to answer with an error code."""

import http.client
import json
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import pytest
from conftest import model

from crashval.comparisons.teach import TeachServer, authority, bind_address, printable
from crashval.reference import ModelError

QUICK = {"step": "1e-4", "method": "newmark"}  # a run of milliseconds


@pytest.fixture
def runs(served, monkeypatch):
    """The controls of every run `served` makes during the test."""
    made = []
    answer = served.answer

    def counted(query):
        made.append(query)
        return answer(query)
    monkeypatch.setattr(served, "answer", counted)
    return made


def _own(server) -> str:
    return f"127.0.0.1:{server.port}"


def _request(server, method: str, path: str, headers: dict | None = None, body: bytes | None = None,
             host: str | list[str] | None = "own") -> tuple[int, http.client.HTTPMessage, bytes]:
    """(status, headers, body) of one request with exactly the Host header(s) given (None: none)."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    try:
        conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        for h in [_own(server)] if host == "own" else [] if host is None else [host] if isinstance(host, str) else host:
            conn.putheader("Host", h)
        for k, v in (headers or {}).items():
            conn.putheader(k, v)
        if body is not None:
            conn.putheader("Content-Length", str(len(body)))
        conn.endheaders(body)
        r = conn.getresponse()
        return r.status, r.headers, r.read()
    finally:
        conn.close()


def _run(server, controls: dict | None = None, headers: dict | None = None, **kw):
    """The page's own request for a run: a POST of the controls as JSON."""
    return _request(server, "POST", "/api/run", {"Content-Type": "application/json", **(headers or {})},
                    json.dumps(QUICK if controls is None else controls).encode(), **kw)


def _refused_plainly(status: int, headers, body: bytes, code: int) -> None:
    assert status == code, (status, body)
    assert headers["Content-Type"].startswith("text/plain") and len(body) < 200 and body.count(b"\n") == 1, body
    assert "Access-Control-Allow-Origin" not in headers


def test_a_foreign_host_is_misdirected_and_runs_nothing(served, runs):
    # DNS rebinding: evil.example resolves to 127.0.0.1, so the browser sends Host: evil.example.
    port = served.port
    for host in ("evil.example", f"evil.example:{port}", f"localhost.evil.example:{port}", f"127.0.0.1:{port + 1}",
                 "127.0.0.1", f"127.0.0.1:{port}.evil.example", f"[::1]:{port}x", f"::1:{port}", "", None,
                 [_own(served), "evil.example"]):
        _refused_plainly(*_run(served, host=host), 421)
        _refused_plainly(*_request(served, "GET", "/", host=host), 421)
    assert runs == []


def test_the_servers_own_names_are_answered(served, runs):
    port = served.port
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"LocalHost:{port}", f"[::1]:{port}"):
        status, headers, body = _run(served, host=host)
        assert status == 200 and json.loads(body)["status"] == "ok", (host, status, body)
        assert "Access-Control-Allow-Origin" not in headers and headers["X-Frame-Options"] == "DENY"
    status, _, page = _request(served, "GET", "/", host=f"localhost:{port}")
    assert status == 200 and b"crashval teach" in page
    assert len(runs) == 4


def test_another_origin_is_forbidden(served, runs):
    port = served.port
    for origin in ("http://evil.example", f"http://evil.example:{port}", f"http://localhost:{port + 1}", "null",
                   f"https://127.0.0.1:{port}", f"http://127.0.0.1:{port}/x", f"http://localhost:{port}", ""):
        _refused_plainly(*_run(served, headers={"Origin": origin}), 403)
    assert runs == []
    # The page's own fetch (same origin, as Chromium sends it) runs.
    status, _, body = _run(served, headers={"Origin": f"http://127.0.0.1:{port}", "Sec-Fetch-Site": "same-origin"})
    assert status == 200 and json.loads(body)["status"] == "ok"
    status, _, _ = _run(served, headers={"Origin": f"http://localhost:{port}"}, host=f"localhost:{port}")
    assert status == 200 and len(runs) == 2


def test_a_request_another_site_started_is_forbidden(served, runs):
    for site in ("cross-site", "same-site", "nonsense"):  # same-site: another port of 127.0.0.1 is one
        _refused_plainly(*_run(served, headers={"Sec-Fetch-Site": site}), 403)
        _refused_plainly(*_request(served, "GET", "/", {"Sec-Fetch-Site": site}), 403)
    assert runs == []
    for site in ("same-origin", "none"):  # the page's own requests; the address typed in
        assert _request(served, "GET", "/", {"Sec-Fetch-Site": site})[0] == 200


def test_a_simple_request_cannot_run(served, runs):
    # What an <img>, a link or a <form> of another site can send without a preflight.
    _refused_plainly(*_request(served, "GET", "/api/run?step=1e-4&method=newmark"), 405)
    _refused_plainly(*_request(served, "GET", "/api/run"), 405)
    for kind in ("application/x-www-form-urlencoded", "multipart/form-data; boundary=x", "text/plain", None):
        headers = {} if kind is None else {"Content-Type": kind}
        _refused_plainly(*_request(served, "POST", "/api/run", headers, b"step=1e-4&method=newmark"), 415)
    _refused_plainly(*_request(served, "POST", "/api/run", {"Content-Type": "text/plain"}, json.dumps(QUICK).encode()),
                     415)
    # No preflight is ever granted, and no answer lets another origin read it.
    status, headers, _ = _request(served, "OPTIONS", "/api/run", {"Origin": "http://evil.example",
                                                                  "Access-Control-Request-Method": "POST"})
    assert status >= 400 and not any(k.lower().startswith("access-control-") for k in headers)
    assert runs == []


def test_a_bad_body_is_one_line_naming_it(served, runs):
    for body in (b"step=1e-4", b"[1, 2]", b"\xff\xfe", b"[" * 16_000):
        status, _, answer = _request(served, "POST", "/api/run", {"Content-Type": "application/json"}, body)
        message = json.loads(answer)["message"]
        assert status == 400 and message.startswith("body: ") and "allowed" in message and "\n" not in message
    status, _, answer = _run(served, {"step": ["1e-4"]})
    assert status == 400 and json.loads(answer)["message"].startswith("step: ")
    with socket.create_connection(("127.0.0.1", served.port), timeout=10) as sock:  # refused before its body
        sock.sendall(f"POST /api/run HTTP/1.0\r\nHost: {_own(served)}\r\nContent-Type: application/json\r\n"
                     "Content-Length: 20000\r\n\r\n".encode())
        assert sock.recv(100).startswith(b"HTTP/1.0 413")
    status, _, _ = _request(served, "POST", "/api/run", {"Content-Type": "application/json"})
    assert status == 411
    assert runs == []
    status, _, answer = _run(served, {"step": 1e-4, "method": "newmark"})  # numbers are read as the page's strings
    assert status == 200 and json.loads(answer)["status"] == "ok" and len(runs) == 1


@pytest.mark.parametrize("host", ["", "example.com", "127.0.0.1 ", "256.0.0.1", "[::1]", "*", "0"])
def test_host_must_name_an_address(refused, monkeypatch, tmp_path, host):
    # '' used to bind every interface (0.0.0.0); refused before binding, so nothing is served.
    monkeypatch.setattr(TeachServer, "serve", lambda self: pytest.fail(f"served on {self.url}"))
    err = refused(["teach", "--host", host, "--no-browser", "--port", "0"], "--host", tmp_path / "nothing")
    assert err.startswith("crashval: error: --host: ") and "allowed: an IP address of this machine or localhost" in err


def test_the_addresses_host_accepts():
    assert bind_address("localhost") == "127.0.0.1" and bind_address("::1") == "::1"
    assert bind_address("0.0.0.0") == "0.0.0.0" and bind_address("192.168.1.5") == "192.168.1.5"
    with pytest.raises(ModelError, match="^--host: ''"):
        bind_address("")
    assert authority("LOCALHOST:80") == ("localhost", 80) == authority("localhost")
    assert authority("[::1]:8765") == ("::1", 8765) and authority("::1:8765") is None
    assert authority("127.0.0.1:8765/x") is None and authority("127.0.0.1:99999") == ("127.0.0.1", 99999)


def test_binding_beyond_loopback_warns_and_still_refuses_names(capsys):
    s = TeachServer(model("seed"), host="0.0.0.0", port=0)
    try:
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "WARNING" in err and "other machines" in err and "runs anything" in err, err
        thread = threading.Thread(target=s.serve, daemon=True)
        thread.start()
        assert _request(s, "GET", "/api/layout")[0] == 200  # every address of this machine: any IP address
        assert _request(s, "GET", "/api/layout", host=f"localhost:{s.port}")[0] == 200
        assert _request(s, "GET", "/api/layout", host=f"evil.example:{s.port}")[0] == 421
    finally:
        s.stop()
    assert capsys.readouterr().err == ""


def test_loopback_says_nothing_and_stops_unserved(capsys):
    s = TeachServer(model("seed"), port=0)
    stopping = threading.Thread(target=s.stop, daemon=True)  # never served: stop() used to wait for ever
    stopping.start()
    stopping.join(10)
    assert not stopping.is_alive() and capsys.readouterr().err == ""


def _reset(sock: socket.socket) -> None:
    """Close with an RST, as a killed client's socket does."""
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    sock.close()


def _run_bytes(port: int, controls: dict) -> bytes:
    body = json.dumps(controls).encode()
    return (f"POST /api/run HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\n\r\n").encode() + body


def test_an_abandoned_request_is_silent_and_the_server_goes_on(served, runs, capsys):
    capsys.readouterr()
    with served.lock:  # the run waits here; its client leaves meanwhile, so the answer meets a reset socket
        sock = socket.create_connection(("127.0.0.1", served.port))
        sock.sendall(_run_bytes(served.port, QUICK))
        deadline = time.time() + 10
        while not runs and time.time() < deadline:
            time.sleep(0.02)
        time.sleep(0.1)
        _reset(sock)
    half = socket.create_connection(("127.0.0.1", served.port))  # leaves in the middle of its request line
    half.sendall(b"POST /api/r")
    time.sleep(0.2)
    _reset(half)
    deadline = time.time() + 10
    while served.httpd.connections and time.time() < deadline:  # each handler has met its client's reset
        time.sleep(0.02)
    assert not served.httpd.connections
    status, _, body = _run(served)
    assert status == 200 and json.loads(body)["status"] == "ok" and len(runs) == 2
    assert capsys.readouterr().err == ""


def test_nothing_raw_from_a_client_reaches_the_terminal(served, runs, capsys):
    assert printable("a\x1b[2J\r\nb\u202ec\x9b\ud800\xe9") == "a\\x1b[2J\\x0d\\x0ab\\u202ec\\x9b\\ud800\\xe9"
    capsys.readouterr()
    own = _own(served).encode()
    for raw in (b"G\x1b[2JET /\x07 HTTP/1.0\r\n\r\n", b"GET /\x1b]0;owned\x07 HTTP/1.0\r\nHost: " + own + b"\r\n\r\n",
                b"GET / HTTP/1.0\x1b[31m\r\n\r\n", b"\x9b31m\x1b[H\r\n\r\n", b"GET /" + b"\x1b" * 70_000 + b" HTTP/1.0\r\n\r\n"):
        try:
            with socket.create_connection(("127.0.0.1", served.port), timeout=10) as sock:
                sock.sendall(raw)
                sock.shutdown(socket.SHUT_WR)
                while sock.recv(65536):
                    pass
        except ConnectionError:  # the long line: answered 414 and closed before all of it was read
            pass
    err = capsys.readouterr().err
    assert runs == [] and err.count("\n") <= 4, err
    assert all(line.startswith("crashval teach: ") for line in err.splitlines()), err
    assert all(" " <= c <= "~" for c in err.replace("\n", "")), ascii(err)


def test_ctrl_c_with_connections_open_is_one_line(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "crashval", "teach", "--port", "0", "--no-browser"],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        line = ""
        while "http://" not in line and proc.poll() is None:
            line = proc.stderr.readline()
        assert "http://127.0.0.1:" in line, line
        port = int(line.split()[2].rstrip("/").rsplit(":", 1)[1])
        abandoned = socket.create_connection(("127.0.0.1", port))  # a run of a second, left after 0.3 s
        abandoned.sendall(_run_bytes(port, {"step": "1e-6"}))
        time.sleep(0.3)
        _reset(abandoned)
        with socket.create_connection(("127.0.0.1", port), timeout=60) as sock:  # waits for the abandoned run
            sock.sendall(_run_bytes(port, QUICK))
            assert sock.recv(100).startswith(b"HTTP/1.0 200")
        idle = socket.create_connection(("127.0.0.1", port), timeout=10)
        idle.sendall(b"GET / HTTP/1.1\r\n")  # half a request when Ctrl-C comes
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=20)
        err = proc.stderr.read()
        try:
            assert idle.recv(100) == b""
        except ConnectionResetError:
            pass
        idle.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 130 and err == "crashval: interrupted\n", err
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=5)
    assert list(tmp_path.iterdir()) == []
