"""The lab server's parts on their own: the components whitelist, the login rules, the gate."""

import json
import socket
import struct
import subprocess
import sys
import tempfile
import time

import pytest
from probe import REPO

sys.path.insert(0, str(REPO / "deploy"))

import lab_components
import lab_login
from tornado.web import HTTPError

# ------------------------------------------------------------------ /components


@pytest.mark.parametrize(
    "path",
    [
        "this/x/__css__/y",  # not loaded: never imported to find out
        "certifi.__main__/x/__css__/y",
        "os/system/__css__/y",  # loaded, but not a class
        "json/JSONDecoder/__css__/y",  # a class, but no Panel component
        "panel/BootstrapTemplate/_css/bootstrap.css",  # not defined in that module
        "panel.template.bootstrap/../_css/x",
        "x",
    ],
)
def test_components_whitelist_refuses_without_importing(path):
    before = set(sys.modules)
    with pytest.raises(HTTPError) as err:
        lab_components.declared_component(path)
    assert err.value.status_code in (400, 404)
    assert set(sys.modules) == before, set(sys.modules) - before


def test_components_whitelist_finds_a_loaded_component():
    from panel.template import BootstrapTemplate

    module, cls = lab_components.declared_component(
        "panel.template.bootstrap/BootstrapTemplate/_css/bootstrap.css"
    )
    assert cls is BootstrapTemplate and module.__name__ == "panel.template.bootstrap"


# ------------------------------------------------------------------------ login


@pytest.mark.parametrize(
    ("url", "ok"),
    [
        ("/app", True),
        ("/app?lambda_m=1.2&segments=17", True),
        ("/", True),
        ("///evil.example.com", False),
        ("//evil.example.com", False),
        ("/\\evil.example.com", False),
        ("\\\\evil.example.com", False),
        ("https://evil.example.com/app", False),
        ("javascript:alert(1)", False),
        ("/\t/evil.example.com", False),
        ("/\n/evil.example.com", False),
        ("app", False),
        ("/" + "a" * 5000, False),
        ("", False),
    ],
)
def test_only_same_site_paths_may_follow_a_login(url, ok):
    assert (lab_login.safe_next(url) == url) is ok


def test_next_must_stay_under_the_prefix():
    assert lab_login.safe_next("/muscle/app", "/muscle") == "/muscle/app"
    assert lab_login.safe_next("/other/app", "/muscle") is None
    assert lab_login.safe_next("/musclex", "/muscle") is None


def test_throttle_delay_doubles_after_the_free_attempts_and_is_forgotten():
    now = [1000.0]
    t = lab_login.LoginThrottle(free=3, first_delay=1, max_delay=8, forget_after=60,
                                clock=lambda: now[0])  # fmt: skip
    delays = [t.failed("a")[1] for _ in range(8)]
    assert delays == [0, 0, 0, 1, 2, 4, 8, 8]
    assert t.retry_after("a") == 8 and t.retry_after("b") == 0  # per client
    now[0] += 8
    assert t.retry_after("a") == 0
    now[0] += 61  # a quiet spell: forgotten
    assert t.failed("a") == (1, 0)
    t.succeeded("a")
    assert t.retry_after("a") == 0


def test_throttle_tracks_a_bounded_number_of_clients():
    t = lab_login.LoginThrottle(max_tracked=100)
    for i in range(1000):
        t.failed(f"10.0.{i // 256}.{i % 256}")
    assert len(t._records) == 100


def test_an_ipv6_client_is_throttled_by_its_network():
    key = lab_login.client_key
    assert key("2001:db8:1:2::1") == key("2001:db8:1:2:ffff::9") == "2001:db8:1:2::/64"
    assert key("::ffff:192.0.2.7") == "192.0.2.7" == key("192.0.2.7")


def test_password_check(tmp_path):
    users = tmp_path / "u.json"
    users.write_text(json.dumps({"alice": "A-1"}))
    match = lab_login.password_matches
    assert match("pw", "anyone", "pw") and not match("pw", "anyone", "PW")
    assert match(str(users), "alice", "A-1")
    assert not match(str(users), "alice", "B-2") and not match(str(users), "bob", "A-1")


# ------------------------------------------------------------------------- gate


@pytest.fixture
def gate():
    """A gate process on a loopback socket, with a heartbeat file and its channel."""
    listener = socket.create_server(("127.0.0.1", 0))
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    with tempfile.TemporaryFile() as fh:
        fh.write(struct.pack("d", time.monotonic()))
        fh.flush()
        argv = [sys.executable, "-I", "-S", str(REPO / "deploy" / "lab_gate.py"),
                "--listen", str(listener.fileno()), "--channel", str(theirs.fileno()),
                "--heartbeat", str(fh.fileno()),
                "--path", "/liveness", "--max-lag", "5"]  # fmt: skip
        proc = subprocess.Popen(argv, pass_fds=(listener.fileno(), theirs.fileno(), fh.fileno()))
        theirs.close()
        try:
            yield listener.getsockname()[1], ours, fh, proc
        finally:
            ours.close()  # the gate exits when its channel closes
            proc.wait(5)
            listener.close()


def _ask(port, request):
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(request)
        data = b""
        while chunk := s.recv(4096):
            data += chunk
        return data


def test_gate_answers_the_probe_and_passes_everything_else_on(gate):
    port, channel, _, _ = gate
    reply = _ask(port, b"GET /liveness HTTP/1.1\r\nHost: x\r\n\r\n")
    assert reply.startswith(b"HTTP/1.1 200 OK") and reply.endswith(b'{"/liveness": true}')
    with socket.create_connection(("127.0.0.1", port), timeout=5) as client:
        client.sendall(b"GET /app HTTP/1.1\r\nHost: x\r\n\r\n")
        channel.settimeout(5)
        msg, fds, _, _ = socket.recv_fds(channel, 1024, 1)
        assert len(fds) == 1 and json.loads(msg)[0] == "127.0.0.1"
        with socket.socket(fileno=fds[0]) as passed:
            # nothing was consumed: the server reads the whole request
            assert passed.recv(4096) == b"GET /app HTTP/1.1\r\nHost: x\r\n\r\n"
    with socket.create_connection(("127.0.0.1", port), timeout=5) as client:
        client.sendall(b"GET /liveness?endpoint=/app HTTP/1.1\r\n\r\n")  # the server's check
        _, fds, _, _ = socket.recv_fds(channel, 1024, 1)
        socket.socket(fileno=fds[0]).close()


def test_gate_answers_503_when_the_event_loop_stops_beating(gate):
    port, _, beat, _ = gate
    beat.seek(0)
    beat.write(struct.pack("d", time.monotonic() - 60))
    beat.flush()
    reply = _ask(port, b"GET /liveness HTTP/1.1\r\n\r\n")
    assert reply.startswith(b"HTTP/1.1 503") and b'{"/liveness": false}' in reply
    assert float(reply.split(b"X-Event-Loop-Lag: ")[1].split(b"\r\n")[0]) >= 60


def test_gate_exits_when_the_server_is_gone(gate):
    _, channel, _, proc = gate
    channel.close()
    assert proc.wait(5) == 0


def _passed(channel):
    """The request the gate passed on, read whole from the passed socket."""
    channel.settimeout(5)
    _, fds, _, _ = socket.recv_fds(channel, 1024, 1)
    with socket.socket(fileno=fds[0]) as passed:
        passed.settimeout(2)
        return passed.recv(1 << 20)


@pytest.mark.parametrize(
    ("request_bytes", "code"),
    [
        (b"GET /app?lambda_m=" + b"1" * 100_000 + b" HTTP/1.1\r\nHost: x\r\n\r\n", b"414"),
        (b"GET /app HTTP/1.1\r\nHost: x\r\nCookie: " + b"c" * 50_000 + b"\r\n\r\n", b"431"),
        # what Tornado would take (under its 64 KiB) but a kernel need not hold unread
        (b"GET /app HTTP/1.1\r\n" + b"X-A: 1\r\n" * 5000 + b"\r\n", b"431"),
    ],
    ids=["100 kB address", "50 kB cookie", "5000 headers"],
)
def test_gate_refuses_an_oversized_head_with_a_reply_the_client_reads(gate, request_bytes, code):
    # Tornado closed these without a word (curl: "Empty reply from server")
    port, channel, _, _ = gate
    reply = _ask(port, request_bytes + b"x" * 1_000_000)  # a body too: drained, not reset
    assert reply.startswith(b"HTTP/1.1 " + code), reply[:200]
    assert b"at most 32768 bytes of request line and headers" in reply
    channel.setblocking(False)
    with pytest.raises(BlockingIOError):  # nothing was passed on to the server
        socket.recv_fds(channel, 1024, 1)


def test_gate_waits_for_a_head_that_arrives_in_pieces(gate):
    port, channel, _, _ = gate
    with socket.create_connection(("127.0.0.1", port), timeout=5) as client:
        client.sendall(b"GET /app?a=1 HTTP/1.1\r\nHost: x\r\nCookie: " + b"c" * 20_000)
        time.sleep(0.15)
        client.sendall(b"\r\n\r\n")
        assert _passed(channel).endswith(b"c" * 20_000 + b"\r\n\r\n")


def test_gate_passes_an_unfinished_head_on_at_its_deadline(gate):
    # a slow client is the server's to time out, as before the gate looked at heads
    port, channel, _, _ = gate
    with socket.create_connection(("127.0.0.1", port), timeout=5) as client:
        t0 = time.monotonic()
        client.sendall(b"GET /app HTTP/1.1\r\nHost: x\r\nX-Slow: ")
        assert _passed(channel) == b"GET /app HTTP/1.1\r\nHost: x\r\nX-Slow: "
        assert 0.9 < time.monotonic() - t0 < 3
