"""What the security probes send: raw HTTP, logins, a page session with a query string.

``benchmarks/load/harness.py`` drives sessions of ``/app`` without a query; the
probes here need a query (the student's bad link) and the page's text, so
:class:`PageSession` is a small reader of the Bokeh protocol: GET the page with its
query, open the websocket with the page's token, pull the document, then follow the
server's patches and look for text.
"""

from __future__ import annotations

import asyncio
import json
import re
import socket
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import requests

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks" / "load"))

import harness  # noqa: E402  (benchmarks/load/harness.py: the image's command, run here)

SECRET = "cookie-secret-for-security-tests-0123456789"
PASSWORD = "Lab Pass-42"
AUTH_ENV = {"PANEL_BASIC_AUTH": PASSWORD, "PANEL_COOKIE_SECRET": SECRET}


def lab_server(env=None, extra_args=()) -> harness.LabServer:
    """A context manager: the image's command with the login on (and ``env`` on top)."""
    return harness.LabServer(env={**AUTH_ENV, **(env or {})}, extra_args=extra_args)


def raw_http(port: int, data: bytes, timeout: float = 10.0, read: int = 65536) -> bytes:
    """Send ``data`` as is to 127.0.0.1:``port``; what came back before close or timeout."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(data)
        chunks = []
        try:
            while sum(map(len, chunks)) < read:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                chunks.append(chunk)
        except (TimeoutError, ConnectionResetError):
            pass
    return b"".join(chunks)


def liveness_probes(port: int, path: str, stop_file: str, interval: float = 0.25) -> None:
    """Probe ``path`` until ``stop_file`` exists; one JSON line per probe on stdout.

    Run in its own process (``python probe.py PORT PATH STOP_FILE``), so that the
    test's own threads never delay a probe: what is timed is the server.
    """
    import os

    while not os.path.exists(stop_file):
        t0 = time.perf_counter()
        try:
            # Connection: close, as the gate does: behind nginx (several processes) a
            # kept-alive connection would hold this read until its 5-s timeout
            request = f"GET {path} HTTP/1.1\r\nHost: probe\r\nConnection: close\r\n\r\n"
            reply = raw_http(port, request.encode(), 5)
            lag = re.search(rb"X-Event-Loop-Lag: ([0-9.]+)", reply)
            record = {"status": status_of(reply), "lag": float(lag[1]) if lag else None}
        except OSError as err:
            record = {"status": repr(err), "lag": None}
        record["seconds"] = time.perf_counter() - t0
        print(json.dumps(record), flush=True)
        time.sleep(interval)


def status_of(reply: bytes) -> int | None:
    m = re.match(rb"HTTP/1\.[01] (\d{3})", reply)
    return int(m[1]) if m else None


def login(base: str, password: str = PASSWORD, user: str = "student") -> requests.Session:
    """A logged-in client (the login form, as a browser posts it)."""
    s = requests.Session()
    r = s.post(f"{base}/login", data={"username": user, "password": password}, timeout=60)
    assert "user" in s.cookies, f"login failed: {r.status_code} {r.url}"
    return s


def cookie_header(session: requests.Session | None) -> str | None:
    if session is None:
        return None
    return "; ".join(f"{k}={v}" for k, v in session.cookies.items())


def _texts(models: dict[str, dict[str, Any]]) -> str:
    out = []
    for m in models.values():
        for key in ("text", "object", "value", "title", "search"):
            v = m.get(key)
            if isinstance(v, str):
                out.append(v)
    return "\n".join(out)


def _walk(obj: Any, out: dict[str, dict[str, Any]]) -> None:
    if isinstance(obj, dict):
        if obj.get("type") == "object" and "id" in obj:
            attrs = out.setdefault(obj["id"], {"_name": obj.get("name")})
            attrs.update(obj.get("attributes") or {})
        for v in obj.values():
            _walk(v, out)
    elif isinstance(obj, list):
        for v in obj:
            _walk(v, out)


class PageSession:
    """One page of ``path`` (with its query), read over the Bokeh protocol.

    Like a browser, it sends the cookies the page's answer set with the websocket
    (a sticky proxy's route cookie, for one).
    """

    def __init__(
        self, base: str, path: str, origin: str, cookies: str | None = None, timeout: float = 60
    ) -> None:
        self.base, self.path, self.origin = base.rstrip("/"), path, origin
        self.cookies, self.timeout = cookies, timeout
        self.models: dict[str, dict[str, Any]] = {}
        self.page_status: int | None = None
        self._ws: Any = None

    async def _read(self) -> Any:
        while True:
            fragment = await self._ws.read_message()
            if fragment is None:
                return None
            msg = await self._receiver.consume(fragment)
            if msg is not None:
                return msg

    async def open(self) -> None:
        from bokeh.protocol import Protocol
        from bokeh.protocol.receiver import Receiver
        from tornado.httpclient import AsyncHTTPClient, HTTPRequest
        from tornado.websocket import websocket_connect

        headers = {"Cookie": self.cookies} if self.cookies else {}
        page = await AsyncHTTPClient().fetch(
            HTTPRequest(
                self.base + self.path,
                headers=headers,
                follow_redirects=False,
                request_timeout=self.timeout,
            ),
            raise_error=False,
        )
        self.page_status = page.code
        # As a browser does: cookies the page's answer sets go with its websocket.
        jar = dict(c.split("=", 1) for c in (self.cookies or "").split("; ") if "=" in c)
        for line in page.headers.get_list("Set-Cookie"):
            name, _, value = line.split(";", 1)[0].partition("=")
            jar[name.strip()] = value.strip()
        self.cookies = "; ".join(f"{k}={v}" for k, v in jar.items()) or None
        headers = {"Cookie": self.cookies} if self.cookies else {}
        token = re.search(r'"token":"([^"]+)"', page.body.decode("utf-8", "replace"))
        if page.code != 200 or token is None:
            raise AssertionError(f"GET {self.path}: {page.code}, token {bool(token)}")
        app = self.path.split("?", 1)[0].rstrip("/")
        ws_url = "ws" + self.base[len("http") :] + app + "/ws"
        self._ws = await websocket_connect(
            HTTPRequest(ws_url, headers={**headers, "Origin": self.origin}),
            subprotocols=["bokeh", token[1]],
        )
        self._receiver = Receiver(Protocol())
        ack = await asyncio.wait_for(self._read(), self.timeout)
        assert ack is not None and ack.header["msgtype"] == "ACK"
        await self._send("PULL-DOC-REQ", {})
        while True:
            msg = await asyncio.wait_for(self._read(), self.timeout)
            assert msg is not None, "the server closed the websocket"
            if msg.header["msgtype"] == "PULL-DOC-REPLY":
                break
        _walk(msg.content["doc"], self.models)
        self.roots = msg.content["doc"].get("roots") or []
        ready = {"type": "event", "name": "document_ready", "values": {}}
        await self._send(
            "PATCH-DOC",
            {"events": [{"kind": "MessageSent", "msg_type": "bokeh_event", "msg_data": ready}]},
        )

    async def _send(self, msgtype: str, content: dict[str, Any]) -> None:
        header = {"msgid": uuid.uuid4().hex, "msgtype": msgtype}
        for frame in (json.dumps(header), "{}", json.dumps(content)):
            await self._ws.write_message(frame)

    def text(self) -> str:
        return _texts(self.models)

    async def wait_for_text(self, pattern: str, timeout: float) -> bool:
        """Follow the server's patches until the page's text matches ``pattern``."""
        rx = re.compile(pattern, re.IGNORECASE)
        return await self.wait_for(lambda: bool(rx.search(self.text())), timeout)

    async def wait_for(self, done: Any, timeout: float) -> bool:
        """Follow the server's patches until ``done()`` is true; whether it became so."""
        deadline = time.monotonic() + timeout
        while not done():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                msg = await asyncio.wait_for(self._read(), left)
            except TimeoutError:
                return False
            if msg is None:
                return False
            if msg.header["msgtype"] == "PATCH-DOC":
                for event in msg.content.get("events", []):
                    _walk(event, self.models)
                    model = (event.get("model") or {}).get("id")
                    if event.get("kind") == "ModelChanged" and model:
                        self.models.setdefault(model, {})[event["attr"]] = event.get("new")
        return True

    async def close(self) -> None:
        if self._ws is not None:
            self._ws.close()


if __name__ == "__main__":
    import sys

    liveness_probes(int(sys.argv[1]), sys.argv[2], sys.argv[3])
