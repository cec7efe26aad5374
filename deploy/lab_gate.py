"""The liveness gate: a small process that accepts the lab server's connections.

Started by the server (:class:`lab_liveness.GatedHTTPServer`), never by hand, as::

    python -I -S lab_gate.py --listen FD [--listen FD ...] --channel FD --heartbeat FD
                             --path /liveness --max-lag SECONDS

Standard library only, so it starts in milliseconds and never waits for the server's
interpreter lock (a full garbage collection of a server holding twenty sessions
holds that lock for up to 2 s, measured). For every connection on the listening
sockets it peeks at the request line (``MSG_PEEK``: no byte is consumed) and

* ``GET <path>`` without a query: answers it itself and closes the connection:
  200 ``{"<path>": true}`` while the server's event loop has stamped the heartbeat
  within ``max-lag`` seconds, else 503 ``{"<path>": false}``; the stamp's age is in
  the ``X-Event-Loop-Lag`` header;
* a request whose request line and headers do not end within :data:`HEAD_LIMIT`
  bytes: answers 414 (the request line alone is longer) or 431 with a short message,
  and reads and discards what the client still sends for a moment before closing (so
  that the client reads the answer, not a reset). Tornado would close such a
  connection without a word (past its 64 KiB ``max_header_size``);
* anything else (or an incomplete request by :data:`PEEK_SECONDS`): passes the socket
  to the server over the channel (a Unix socket, ``SCM_RIGHTS``), which serves it as
  if it had accepted it.

The heartbeat is 8 bytes (a ``time.monotonic()`` double) at offset 0 of a shared
file that the server's event loop rewrites every 0.5 s. The gate exits when the
channel closes (the server stopped or died).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import selectors
import signal
import socket
import struct
import sys
import time

PEEK_SECONDS = 1.0
READ_SECONDS = 5.0
MAX_HEAD = 16384
#: the most bytes of request line and headers passed on to the server. Below Tornado's
#: 64 KiB, which a kernel need not buffer unread; nginx's defaults refuse any line
#: over 8 KiB. The dashboard's own links are well under 1 KiB.
HEAD_LIMIT = 32768
#: how long, and how much, the gate reads and discards after refusing a request
DRAIN_SECONDS = 2.0
DRAIN_BYTES = 16 << 20
_REQUEST_LINE = re.compile(rb"^GET ([^ ?#]*)(\?[^ ]*)? HTTP/1\.[01]\r\n")
_METHOD = re.compile(rb"^[A-Z]{1,20} ")
_HEAD_END = re.compile(rb"\r?\n\r?\n")  # as Tornado finds it


def refusal(head: bytes) -> bytes:
    """414 or 431 for a request whose head does not end within HEAD_LIMIT bytes."""
    line_end = head.find(b"\n")
    if line_end < 0 or line_end >= HEAD_LIMIT:
        status = "414 URI Too Long"
        why = (
            "this address is longer. The dashboard's own links are far shorter: open the "
            "page without this query and set the values there."
        )
    else:
        status, why = "431 Request Header Fields Too Large", "this request's headers are longer."
    body = (
        f"{status[4:]}: this server takes at most {HEAD_LIMIT} bytes of request line "
        f"and headers; {why}\n"
    ).encode()
    head_out = (
        f"HTTP/1.1 {status}\r\n"
        "Content-Type: text/plain; charset=utf-8\r\n"
        "Cache-Control: no-store\r\n"
        "Connection: close\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    )
    return head_out.encode() + body


def lag_of(heartbeat_fd: int) -> float:
    """Seconds since the server's event loop last stamped the heartbeat."""
    (stamp,) = struct.unpack("d", os.pread(heartbeat_fd, 8, 0))
    return max(0.0, time.monotonic() - stamp)


def response(path: str, lag: float, max_lag: float) -> bytes:
    alive = lag <= max_lag
    body = json.dumps({path: alive}).encode()
    status = "200 OK" if alive else "503 Service Unavailable"
    head = (
        f"HTTP/1.1 {status}\r\n"
        "Content-Type: application/json\r\n"
        "Cache-Control: no-store\r\n"
        "Connection: close\r\n"
        f"X-Event-Loop-Lag: {lag:.3f}\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    )
    return head.encode() + body


class Gate:
    def __init__(
        self,
        listeners: list[socket.socket],
        channel: socket.socket,
        heartbeat_fd: int,
        path: str,
        max_lag: float,
    ) -> None:
        self.listeners = listeners
        self.channel = channel
        self.heartbeat_fd = heartbeat_fd
        self.path = path
        self.request_prefix = f"GET {path}".encode()
        self.max_lag = max_lag
        self.sel = selectors.DefaultSelector()
        self.deadline: dict[socket.socket, float] = {}
        self.peer: dict[socket.socket, object] = {}
        self.probe: dict[socket.socket, bytes] = {}  # probes being read, their bytes so far
        self.drained: dict[socket.socket, int] = {}  # refused: bytes discarded so far
        self.sleeping: dict[socket.socket, float] = {}
        self.to_pass: collections.deque[socket.socket] = collections.deque()
        for sock in listeners:
            sock.setblocking(False)
            self.sel.register(sock, selectors.EVENT_READ, "accept")
        channel.setblocking(False)
        self.sel.register(channel, selectors.EVENT_READ, "channel")

    def run(self) -> None:
        while True:
            now = time.monotonic()
            wakes = [*self.deadline.values(), *self.sleeping.values()]
            timeout = max(0.0, min(wakes) - now) if wakes else None
            for key, events in self.sel.select(timeout):
                kind, sock = key.data, key.fileobj
                assert isinstance(sock, socket.socket)
                if kind == "accept":
                    self._accept(sock)
                elif kind == "channel":
                    if events & selectors.EVENT_READ and not self._channel_open():
                        return
                    if events & selectors.EVENT_WRITE:
                        self._flush()
                elif kind == "peek":
                    self._peek(sock)
                elif kind == "answer":
                    self._read_and_answer(sock)
                elif kind == "drain":
                    self._drain(sock)
            now = time.monotonic()
            for sock, wake in list(self.sleeping.items()):
                if wake <= now:
                    del self.sleeping[sock]
                    self.sel.register(sock, selectors.EVENT_READ, "peek")
            for sock, deadline in list(self.deadline.items()):
                if deadline <= now:
                    self._expired(sock)

    # -- connections ---------------------------------------------------------------
    def _accept(self, listener: socket.socket) -> None:
        for _ in range(128):
            try:
                conn, address = listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # aborted in the backlog, out of descriptors, ...
                return
            conn.setblocking(False)
            self.peer[conn] = address
            self.deadline[conn] = time.monotonic() + PEEK_SECONDS
            self.sel.register(conn, selectors.EVENT_READ, "peek")

    def _forget(self, conn: socket.socket) -> None:
        self.deadline.pop(conn, None)
        self.sleeping.pop(conn, None)
        try:
            self.sel.unregister(conn)
        except (KeyError, ValueError):
            pass

    def _close(self, conn: socket.socket) -> None:
        self._forget(conn)
        self.peer.pop(conn, None)
        self.probe.pop(conn, None)
        self.drained.pop(conn, None)
        conn.close()

    def _peek(self, conn: socket.socket) -> None:
        try:
            head = conn.recv(HEAD_LIMIT + 1, socket.MSG_PEEK)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            head = b""
        if not head:  # closed or reset before it said anything
            self._close(conn)
            return
        n = min(len(head), len(self.request_prefix))
        if b"\r\n" not in head and head[:n] == self.request_prefix[:n] and len(head) < 2048:
            # A request line in pieces that may still be the probe: look again shortly
            # (the socket stays readable, so it is not watched in between).
            self.sel.unregister(conn)
            self.sleeping[conn] = time.monotonic() + 0.01
            return
        match = _REQUEST_LINE.match(head)
        if match and match[1].decode("latin-1") == self.path and not match[2]:
            self.sel.modify(conn, selectors.EVENT_READ, "answer")
            self.deadline[conn] = time.monotonic() + READ_SECONDS
            self.probe[conn] = b""
            self._read_and_answer(conn)
        elif _METHOD.match(head) and not _HEAD_END.search(head):
            if len(head) > HEAD_LIMIT:
                self._refuse(conn, head)
                return
            # an HTTP head still arriving: look again, less often the longer it takes
            # (until the deadline, which passes it on as it is)
            waited = time.monotonic() - (self.deadline[conn] - PEEK_SECONDS)
            self.sel.unregister(conn)
            self.sleeping[conn] = time.monotonic() + min(0.2, max(0.01, waited / 4))
        else:
            self._pass(conn)

    def _refuse(self, conn: socket.socket, head: bytes) -> None:
        try:
            conn.setblocking(True)
            conn.settimeout(1.0)
            conn.sendall(refusal(head))
            conn.shutdown(socket.SHUT_WR)
            conn.setblocking(False)
        except OSError:
            self._close(conn)
            return
        self.sel.modify(conn, selectors.EVENT_READ, "drain")
        self.deadline[conn] = time.monotonic() + DRAIN_SECONDS
        self.drained[conn] = 0

    @staticmethod
    def _recv(conn: socket.socket, size: int) -> bytes | None:
        """What the client sent (b"" once it closed or failed), None if nothing yet."""
        try:
            return conn.recv(size)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            return b""

    def _drain(self, conn: socket.socket) -> None:
        while (chunk := self._recv(conn, 65536)) is not None:
            self.drained[conn] += len(chunk)
            if not chunk or self.drained[conn] > DRAIN_BYTES:
                self._close(conn)
                return

    def _read_and_answer(self, conn: socket.socket) -> None:
        chunk = self._recv(conn, 4096)
        if chunk is None:
            return
        if not chunk:
            self._close(conn)
            return
        head = self.probe[conn] + chunk
        if b"\r\n\r\n" not in head and len(head) < MAX_HEAD:
            self.probe[conn] = head
            return
        lag = lag_of(self.heartbeat_fd)
        try:
            conn.setblocking(True)
            conn.settimeout(1.0)
            conn.sendall(response(self.path, lag, self.max_lag))
        except OSError:
            pass
        if lag > self.max_lag:
            print(f"liveness gate: the event loop has not run for {lag:.1f} s", file=sys.stderr)
        self._close(conn)

    def _expired(self, conn: socket.socket) -> None:
        if conn in self.probe or conn in self.drained:
            self._close(conn)  # a probe that never finished its request, or a refused one
        else:
            self._pass(conn)  # said nothing (yet): the server's own timeouts apply

    # -- the channel to the server -------------------------------------------------
    def _pass(self, conn: socket.socket) -> None:
        self._forget(conn)
        self.to_pass.append(conn)
        self._flush()

    def _flush(self) -> None:
        while self.to_pass:
            conn = self.to_pass[0]
            address = self.peer.get(conn)
            try:
                socket.send_fds(self.channel, [json.dumps(address).encode()], [conn.fileno()])
            except (BlockingIOError, InterruptedError):
                break
            except OSError as err:
                print(f"liveness gate: cannot pass a connection on: {err}", file=sys.stderr)
                sys.exit(1)
            self.to_pass.popleft()
            self.peer.pop(conn, None)
            conn.close()
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if self.to_pass else 0)
        self.sel.modify(self.channel, events, "channel")

    def _channel_open(self) -> bool:
        try:
            return self.channel.recv(16) != b""
        except (BlockingIOError, InterruptedError):
            return True
        except OSError:
            return False


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lab_gate.py")
    parser.add_argument("--listen", type=int, action="append", required=True)
    parser.add_argument("--channel", type=int, required=True)
    parser.add_argument("--heartbeat", type=int, required=True)
    parser.add_argument("--path", required=True)
    parser.add_argument("--max-lag", type=float, required=True)
    args = parser.parse_args(argv)
    # Ctrl-C in a terminal reaches the whole process group; the gate stops when the
    # server closes the channel, after the server has stopped.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    listeners = [socket.socket(fileno=fd) for fd in args.listen]
    channel = socket.socket(fileno=args.channel)
    Gate(listeners, channel, args.heartbeat, args.path, args.max_lag).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
