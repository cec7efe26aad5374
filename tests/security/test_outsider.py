"""Beyond issue 9: what an outsider tries against routes we did not write, and signals.

Bokeh's and Panel's routes (``/static``, ``/app/autoload.js``, ``/app/metadata``,
``/app/ws``, ``/admin``, ``/login``, ``/logout``, ``/liveness?endpoint=``), malformed
or oversized HTTP, slow clients, hostile websocket traffic and link values, and the
signals an operator or orchestrator sends. After each, the server must still answer
``/liveness`` and serve a logged-in page. Bounded in requests and time.
"""

import asyncio
import json
import re
import signal
import socket
import time

import psutil
import pytest
import requests
from probe import PageSession, cookie_header, lab_server, login, raw_http, status_of
from tornado.httpclient import HTTPRequest
from tornado.websocket import websocket_connect

pytestmark = pytest.mark.slow


def _run(coro):
    return asyncio.run(coro)


def _healthy(server):
    assert server.proc.poll() is None, "the server stopped"
    assert server.liveness(timeout=5) == 200
    s = login(server.base_url)
    assert '"token"' in s.get(f"{server.base_url}/app", timeout=120).text


# ---------------------------------------------------------------- static files


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    "path",
    [
        "/static/../../../../etc/passwd",
        "/static/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
        "/static/extensions/panel/../../../../../../etc/passwd",
        "/static/extensions/panel/%2e%2e/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
        "/static/extensions/..%2f..%2f..%2f..%2fetc/passwd",
        "/app/static/..%2f..%2f..%2f..%2fetc/passwd",
        "/components/panel.template.bootstrap/BootstrapTemplate/_css/..%2f..%2f..%2fetc/passwd",
    ],
)
def test_static_routes_stay_inside_their_folders(auth_server, path):
    reply = raw_http(auth_server.port, f"GET {path} HTTP/1.1\r\nHost: x\r\n\r\n".encode(), 10)
    assert status_of(reply) in (302, 400, 403, 404), reply[:200]
    assert b"root:" not in reply


# ------------------------------------------------------------- without a login


@pytest.mark.timeout(60)
def test_anonymous_routes_give_no_session(auth_server):
    base = auth_server.base_url
    for path in (
        "/app",
        "/app/autoload.js?bokeh-autoload-element=x&bokeh-app-path=/app",
        "/app/metadata",
        "/admin",
        "/components/panel.template.bootstrap/BootstrapTemplate/_css/bootstrap.css",
    ):
        r = requests.get(base + path, timeout=30, allow_redirects=False)
        assert r.status_code in (302, 403, 404), (path, r.status_code)
        assert '"token"' not in r.text and "token" not in r.headers.get("Location", "")
    r = requests.get(f"{base}/app/ws", timeout=10, headers={"Origin": auth_server.origin})
    assert r.status_code in (400, 403)
    assert auth_server.proc.poll() is None


@pytest.mark.timeout(60)
def test_login_page_shows_only_its_own_message_and_loads_nothing_from_outside(auth_server):
    base = auth_server.base_url
    r = requests.get(f"{base}/login", params={"error": "<script>x()</script> moved to evil"})
    assert r.status_code == 200
    assert "<script>x()" not in r.text and "evil" not in r.text
    assert "Invalid username or password" in r.text
    assert not re.search(r"(src|href)=\"https?://", r.text), "the login page needs the internet"
    r = requests.get(f"{base}/login", params={"next": "/" + "a" * 60000}, timeout=30)
    assert len(r.headers.get("Set-Cookie", "")) < 4096  # no 60 kB reflected into a cookie
    r = requests.get(f"{base}/logout", timeout=30)
    assert r.status_code == 200 and not re.search(r"(src|href)=\"https?://", r.text)


@pytest.mark.timeout(60)
def test_a_forged_host_header_does_not_reach_a_redirect(auth_server):
    for path in ("/", "/app", "/login?next=/app"):
        reply = raw_http(
            auth_server.port, f"GET {path} HTTP/1.1\r\nHost: evil.example.com\r\n\r\n".encode(), 5
        )
        location = re.search(rb"Location: ([^\r]*)", reply)
        assert location is None or b"evil" not in location[1], reply[:300]


# ------------------------------------------------------ malformed or oversized


OVERSIZED = {
    "100 kB header": b"GET /app HTTP/1.1\r\nHost: x\r\nX-A: " + b"a" * 100_000 + b"\r\n\r\n",
    "5000 headers": b"GET /app HTTP/1.1\r\nHost: x\r\n"
    + b"".join(b"X-%d: 1\r\n" % i for i in range(5000))
    + b"\r\n",
    "1 MB query": b"GET /app?" + b"a=1&" * 250_000 + b" HTTP/1.1\r\nHost: x\r\n\r\n",
    "10 MB login form": b"POST /login HTTP/1.1\r\nHost: x\r\nContent-Length: 10000000\r\n"
    b"Content-Type: application/x-www-form-urlencoded\r\n\r\n" + b"a" * 10_000_000,
    "TLS to plain HTTP": b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + b"\x00" * 500,
    "request smuggling": b"POST /login HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n"
    b"Content-Length: 5\r\n\r\n0\r\n\r\nGET /admin HTTP/1.1\r\n\r\n",
    "HTTP/0.9": b"GET /\r\n\r\n",
    "unknown method": b"BREW /app HTTP/1.1\r\nHost: x\r\n\r\n",
    "NUL in path": b"GET /app%00 HTTP/1.1\r\nHost: x\r\n\r\n",
}

#: heads past what the server reads (Tornado closed these without a reply)
TOO_LONG_HEADS = ("100 kB header", "5000 headers", "1 MB query")


@pytest.mark.timeout(180)
def test_malformed_and_oversized_requests_leave_the_server_serving(auth_server):
    for name, data in OVERSIZED.items():
        t0 = time.monotonic()
        try:
            reply = raw_http(auth_server.port, data, timeout=5)
        except OSError:  # closed on us mid-send: also a refusal
            reply = b""
        code = status_of(reply)
        if name in TOO_LONG_HEADS:  # the gate's answer, or nginx's with several processes
            assert code in (400, 414, 431), (name, reply[:200])
        # 414: nginx's refusal of a long request line, with several processes
        assert code is None or code in (302, 400, 404, 405, 413, 414, 431), (name, reply[:200])
        assert time.monotonic() - t0 < 15, name
        assert auth_server.proc.poll() is None, f"{name} stopped the server"
    _healthy(auth_server)


@pytest.mark.timeout(120)
def test_three_hundred_slow_clients_do_not_block_the_others(auth_server):
    slow = []
    try:
        for _ in range(300):
            s = socket.create_connection(("127.0.0.1", auth_server.port), timeout=5)
            s.sendall(b"GET /app HTTP/1.1\r\nHost: x\r\nX-Slow: ")  # and never the rest
            slow.append(s)
        time.sleep(1.5)
        t0 = time.monotonic()
        assert requests.get(f"{auth_server.base_url}/liveness", timeout=5).status_code == 200
        assert requests.get(f"{auth_server.base_url}/login", timeout=10).status_code == 200
        assert time.monotonic() - t0 < 5
        _healthy(auth_server)
    finally:
        for s in slow:
            s.close()


@pytest.mark.timeout(180)
def test_repeated_endpoint_checks_build_the_app_at_most_once_a_minute(auth_server):
    url = f"{auth_server.base_url}/liveness?endpoint=/app"
    assert requests.get(url, timeout=120).json() == {"/app": True}  # may build once
    t0 = time.monotonic()
    for _ in range(20):
        assert requests.get(url, timeout=30).json() == {"/app": True}
    # Panel's handler builds the whole dashboard (seconds) for every one of these.
    assert time.monotonic() - t0 < 5


# ----------------------------------------------------------------- websocket


async def _ws(server, cookies, token, origin=None, send=(), until=None):
    """Connect to /app/ws and send ``send``; every frame received until the server closes
    (None), a frame contains ``until``, or it is quiet for 10 s (90 s while ``until`` is
    awaited: a loaded machine answers late); or the refusal of the connection as a string."""
    headers = {"Origin": origin or server.origin}
    if cookies:
        headers["Cookie"] = cookies
    url = server.base_url.replace("http", "ws", 1) + "/app/ws"
    try:
        ws = await websocket_connect(
            HTTPRequest(url, headers=headers), subprotocols=["bokeh", token]
        )
    except Exception as err:
        return f"refused: {err}"
    frames = []
    try:
        if send:  # as BokehJS does: wait for the ACK (Bokeh drops what comes before it)
            frames.append(await asyncio.wait_for(ws.read_message(), 90))
            if frames[-1] is None:
                return frames
        for frame in send:
            await ws.write_message(frame)
        quiet = 90 if until else 10
        while (frame := await asyncio.wait_for(ws.read_message(), quiet)) is not None:
            if isinstance(frame, bytes):  # a patch's buffer (the page's plots' data)
                frame = f"<{len(frame)} bytes>"
            frames.append(frame)
            if until and until in frame:
                ws.close()
                return frames
        frames.append(None)
    except TimeoutError:
        pass  # still open, quiet
    except Exception:
        frames.append(None)  # closed while we wrote
    ws.close()
    return frames


def _token(student, server) -> str:
    """The session token of a page just opened."""
    page = student.get(f"{server.base_url}/app", timeout=120).text
    return re.search(r'"token":"([^"]+)"', page)[1]


@pytest.mark.timeout(240)
def test_hostile_websocket_traffic_is_refused_and_the_server_goes_on(auth_server):
    student = login(auth_server.base_url)
    cookies = cookie_header(student)
    token = _token(student, auth_server)

    async def probes():
        out = {}
        out["bad origin"] = await _ws(auth_server, cookies, token, origin="http://evil.example")
        out["no cookie"] = await _ws(auth_server, None, token)
        out["forged token"] = await _ws(auth_server, cookies, "eyJhbGciOi.x.y")
        out["garbage frames"] = await _ws(auth_server, cookies, token, send=["{not json"] * 3)
        header = json.dumps({"msgid": "1", "msgtype": "PATCH-DOC"})
        for size in ("0.5 MB", "2 MB"):  # a valid, harmless patch, padded
            pad = "x" * int(float(size.split()[0]) * (1 << 20))
            content = json.dumps({"events": [], "pad": pad})
            until = '"OK"' if size == "0.5 MB" else None  # the small one is answered
            fresh = _token(student, auth_server)  # a session the probes above did not touch
            out[size] = await _ws(
                auth_server, cookies, fresh, send=[header, "{}", content], until=until
            )
        return out

    out = _run(probes())
    assert out["bad origin"].startswith("refused") and "403" in out["bad origin"]
    assert out["no cookie"].startswith("refused") and "403" in out["no cookie"]
    assert out["forged token"] == [None]  # closed without an ACK
    assert out["garbage frames"][-1] is None  # closed
    small = out["0.5 MB"]
    assert any('"OK"' in (f or "") for f in small) and small[-1] is not None, (
        [(f or "closed")[:80] for f in small],
        auth_server.log()[-3000:],
    )
    assert out["2 MB"][-1] is None and not any('"OK"' in (f or "") for f in out["2 MB"])
    _healthy(auth_server)


@pytest.mark.timeout(240)
@pytest.mark.parametrize(
    ("query", "message"),
    [
        ("lambda_m=nan", r"lambda_m must be a number in \[0\.4, 1\.8\]"),
        ("segments=1e9", r"segments must be a whole number"),
        ("curves=../../etc/passwd", r"curves must be one of"),
        ("seed=99999999999999999999999", r"seed must be a whole number"),
    ],
)
def test_hostile_link_values_get_the_usual_message(auth_server, query, message):
    student = login(auth_server.base_url)

    async def probe():
        page = PageSession(
            auth_server.base_url, f"/app?{query}", auth_server.origin, cookie_header(student)
        )
        await page.open()
        try:
            return await page.wait_for_text("Not applied.*" + message, 30)
        finally:
            await page.close()

    assert _run(probe())
    assert auth_server.proc.poll() is None


# -------------------------------------------------------------- admin, signals


@pytest.mark.timeout(180)
def test_admin_pages_are_behind_the_login():
    server = lab_server(extra_args=["--admin"])
    with server:
        r = requests.get(f"{server.base_url}/admin", timeout=30, allow_redirects=False)
        assert r.status_code == 302 and "/login" in r.headers["Location"]
        r = requests.get(f"{server.base_url}/admin/ws", timeout=30, allow_redirects=False)
        assert r.status_code in (400, 403)
        assert login(server.base_url).get(f"{server.base_url}/admin", timeout=60).ok
    server.cleanup()


def _family(server):
    proc = psutil.Process(server.proc.pid)
    return [proc, *proc.children(recursive=True)]


@pytest.mark.timeout(120)
def test_ctrl_c_stops_the_server_and_its_gate():
    server = lab_server()
    with server:
        family = _family(server)
        assert any("lab_gate.py" in " ".join(p.cmdline()) for p in family)
        server.proc.send_signal(signal.SIGINT)
        _, alive = psutil.wait_procs(family, timeout=10)
        assert not alive, alive
    server.cleanup()


@pytest.mark.timeout(120)
def test_a_killed_server_leaves_no_gate_behind():
    server = lab_server()
    with server:
        family = _family(server)
        server.proc.kill()  # SIGKILL: no clean-up at all
        _, alive = psutil.wait_procs(family, timeout=10)
        assert not alive, alive
    server.cleanup()


@pytest.mark.timeout(180)
def test_a_killed_gate_leaves_the_server_serving_on_its_own_loop():
    server = lab_server(env={"PANEL_NUM_PROCS": "1"})  # one server, its one gate
    with server:
        (gate,) = [p for p in _family(server) if "lab_gate.py" in " ".join(p.cmdline())]
        gate.kill()
        gate.wait(10)
        deadline = time.monotonic() + 10
        while server.liveness(timeout=2) != 200 and time.monotonic() < deadline:
            time.sleep(0.2)
        _healthy(server)
        assert "the liveness gate stopped" in server.log()
    server.cleanup()


@pytest.mark.timeout(240)
def test_sigterm_stops_every_process_of_a_two_process_server():
    server = lab_server(env={"PANEL_NUM_PROCS": "2"})
    with server:
        family = _family(server)  # the supervisor, two servers and their gates, nginx
        assert len(family) >= 6, family
        t0 = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)  # the parent dies of it at once
        _, alive = psutil.wait_procs(family, timeout=10)
        assert not alive, f"left running {time.monotonic() - t0:.0f} s after SIGTERM: {alive}"
    server.cleanup()
