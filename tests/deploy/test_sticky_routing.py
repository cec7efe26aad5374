"""Several single-process servers behind nginx: each page and its websocket on one process.

Runs Debian's nginx (``make nginx`` installs it; ``make test`` does) with the
documented configuration ``deploy/nginx/muscle-core.conf``, in front of two lab
servers started from the image's command, and counts the documents Panel builds
("Session ... launching" in each server's log) against the pages opened. A page
whose websocket reaches the other process is built twice. Then the same through the
image itself (``PANEL_NUM_PROCS=2``: the entry point's supervisor and nginx).
"""

import asyncio
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import requests
from harness import LabServer, free_port, image_command, image_environment

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "deploy"))
sys.path.insert(0, str(REPO / "tests" / "security"))

import lab_supervisor  # noqa: E402
from probe import PageSession  # noqa: E402

pytestmark = pytest.mark.slow

KEY = "session-signing-key-shared-by-both-servers-0123"
PAGES = 12


@pytest.fixture(scope="module")
def nginx_bin():
    found = shutil.which("nginx") or shutil.which("nginx", path="/usr/sbin")
    if found is None:
        pytest.fail("nginx is not installed: run `make nginx` (make test does)")
    return found


def _launches(log: str) -> int:
    return len(re.findall(r"Session \d+ launching", log))


async def _open_pages(base, origin, n):
    for _ in range(n):
        page = PageSession(base, "/app", origin, timeout=180)
        await page.open()
        assert page.roots, "empty document"
        await page.close()


class Nginx:
    """nginx in the foreground with ``conf``, on ``port``, in a private folder."""

    def __init__(self, binary, tmp: Path, conf: str, port: int):
        self.binary, self.tmp, self.port = binary, tmp, port
        (tmp / "nginx.conf").write_text(conf)

    def __enter__(self):
        self.errors = open(self.tmp / "error.log", "wb")  # closed in __exit__
        self.proc = subprocess.Popen(
            [self.binary, "-e", "stderr", "-p", str(self.tmp), "-c", str(self.tmp / "nginx.conf")],
            stderr=self.errors,
        )
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                requests.get(f"http://127.0.0.1:{self.port}/liveness", timeout=2)
                return self
            except requests.ConnectionError:
                assert self.proc.poll() is None, (self.tmp / "error.log").read_text()
                time.sleep(0.1)
        raise RuntimeError("nginx did not start")

    def __exit__(self, *exc):
        self.proc.send_signal(signal.SIGQUIT)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.errors.close()


@pytest.fixture(scope="module")
def two_servers():
    """Two lab servers, as the documented nginx expects them: X-headers on, one key."""
    front = free_port()
    env = {
        "PANEL_USE_XHEADERS": "true",
        "BOKEH_SECRET_KEY": KEY,
        "PANEL_ALLOW_WEBSOCKET_ORIGIN": f"localhost:{front}",
    }
    servers = [LabServer(env=env), LabServer(env=env)]
    with servers[0], servers[1]:
        yield front, servers
    for s in servers:
        s.cleanup()


def _config(front, servers, tmp, hash_line=None):
    conf = lab_supervisor.nginx_config(
        "127.0.0.1", front, [s.port for s in servers], str(tmp), False
    )
    if hash_line is not None:
        conf, n = re.subn(r"(?m)^    hash \$muscle_key consistent;$", hash_line, conf)
        assert n == 1
    return conf


@pytest.mark.parametrize(
    "hard, files, connections",
    [(None, 40000, 16384), (1 << 20, 40000, 16384), (20000, 20000, 16384), (4096, 4096, 4096)],
)
def test_nginx_asks_for_no_more_open_files_than_it_may_have(
    monkeypatch, tmp_path, hard, files, connections
):
    """nginx cannot raise its open-file limit past the hard limit it inherits (it logged
    an alert outside Docker, hard limit 20000); its connections fit in that limit."""
    import resource

    limit = resource.RLIM_INFINITY if hard is None else hard
    monkeypatch.setattr(resource, "getrlimit", lambda what: (1024, limit))
    conf = lab_supervisor.nginx_config("127.0.0.1", 5100, [5101], str(tmp_path), False)
    assert f"worker_rlimit_nofile {files};" in conf
    assert f"worker_connections {connections};" in conf


def _run_pages(nginx_bin, tmp, front, servers, hash_line=None):
    before = [_launches(s.log()) for s in servers]
    with Nginx(nginx_bin, tmp, _config(front, servers, tmp, hash_line), front):
        asyncio.run(_open_pages(f"http://127.0.0.1:{front}", f"http://localhost:{front}", PAGES))
    time.sleep(0.5)  # the last log lines
    built = [_launches(s.log()) - b for s, b in zip(servers, before, strict=True)]
    print(f"{hash_line or 'route cookie'}: {PAGES} pages, documents built per process {built}")
    # nginx marks a server down for 10 s after one failed request and hashes to the other:
    # its log says why, if all pages went to one process (it did once in CI, [0, 12])
    print("nginx error.log:", (tmp / "error.log").read_text()[-2000:] or "(empty)")
    return built


@pytest.mark.timeout(600)
def test_the_documented_config_builds_each_page_once_and_spreads_browsers(
    nginx_bin, two_servers, tmp_path
):
    front, servers = two_servers
    built = _run_pages(nginx_bin, tmp_path, front, servers)
    assert sum(built) == PAGES, f"{built}: a websocket reached the other process"
    assert min(built) >= 1, f"{built}: every browser on one process (stdout: nginx's log)"


@pytest.mark.timeout(600)
def test_by_client_address_each_page_is_built_once_too(nginx_bin, two_servers, tmp_path):
    front, servers = two_servers
    built = _run_pages(nginx_bin, tmp_path, front, servers, "    hash $remote_addr consistent;")
    assert sum(built) == PAGES and sorted(built) == [0, PAGES], built  # one address here


@pytest.mark.timeout(600)
def test_without_stickiness_pages_are_built_twice(nginx_bin, two_servers, tmp_path):
    """The control: round robin sends a page's websocket to the other process."""
    front, servers = two_servers
    built = _run_pages(nginx_bin, tmp_path, front, servers, "    # (round robin)")
    assert sum(built) > PAGES * 1.5, built


# ------------------------------------------------------------- the image itself


def _tree(server):
    proc = psutil.Process(server.proc.pid)
    return [proc, *proc.children(recursive=True)]


@pytest.mark.timeout(600)
def test_the_image_with_two_processes_keeps_each_page_on_one(nginx_bin):
    # a loop that has not run for 2 s makes its /liveness 503 (the gate answers it)
    server = LabServer(env={"PANEL_NUM_PROCS": "2", "PANEL_LIVENESS_MAX_LAG": "2"})
    with server:
        names = [" ".join(p.cmdline()) for p in _tree(server)]
        assert sum("lab_serve.py" in n for n in names) == 2
        assert sum("nginx: master" in n for n in names) == 1
        asyncio.run(_open_pages(server.base_url, server.origin, 8))
        time.sleep(0.5)
        assert _launches(server.log()) == 8
        r = requests.get(f"{server.base_url}/liveness", timeout=10)
        assert r.status_code == 200 and "X-Event-Loop-Lag" in r.headers
        # the health check asks every server, not the one nginx routes it to
        df = server.dockerfile
        check = image_command(df, df.healthcheck)
        env = image_environment(df, {"PANEL_PORT": str(server.port)})
        ok = subprocess.run(check, env=env, capture_output=True, text=True, timeout=60)
        assert ok.returncode == 0, ok.stderr
        stuck = next(p for p in _tree(server) if "lab_serve.py" in " ".join(p.cmdline()))
        port = int(stuck.cmdline()[stuck.cmdline().index("--port") + 1])
        stuck.suspend()  # a wedged process: its event loop does not run
        time.sleep(3)
        try:
            bad = subprocess.run(check, env=env, capture_output=True, text=True, timeout=60)
        finally:
            stuck.resume()
        assert bad.returncode == 1 and f"127.0.0.1:{port}/liveness" in bad.stderr, bad.stderr
        family = _tree(server)
        t0 = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)
        assert server.proc.wait(12) == 0
        _, alive = psutil.wait_procs(family, timeout=5)
        assert not alive and time.monotonic() - t0 < 10, alive
    server.cleanup()


@pytest.mark.timeout(600)
def test_the_image_with_auto_runs_one_process_per_core(nginx_bin, entrypoint):
    expected, _ = entrypoint.process_count(entrypoint.parse_settings({"PANEL_NUM_PROCS": "auto"}))
    server = LabServer(env={"PANEL_NUM_PROCS": "auto"})
    with server:
        names = [" ".join(p.cmdline()) for p in _tree(server)]
        assert sum("lab_serve.py" in n for n in names) == expected
        assert sum("nginx: master" in n for n in names) == (expected > 1)
        # the count and its reason, for the lab's log (the memory it saw may differ)
        assert re.search(
            rf"PANEL_NUM_PROCS=auto: \d+ usable core\(s\), .*, {expected} process", server.log()
        )
        asyncio.run(_open_pages(server.base_url, server.origin, 4))
        time.sleep(0.5)
        assert _launches(server.log()) == 4
        r = requests.get(f"{server.base_url}/liveness", timeout=10)
        assert r.status_code == 200
        if expected > 1:  # server_tokens off: nginx names itself without its version
            assert r.headers.get("Server") == "nginx"
    server.cleanup()


def test_behind_a_tls_proxy_the_servers_hear_its_scheme(nginx_bin, tmp_path):
    # PANEL_USE_XHEADERS=true: the outer proxy's X-Forwarded-Proto (https) goes on to the
    # servers, not this hop's http; a value other than http or https does not
    conf = lab_supervisor.nginx_config("127.0.0.1", free_port(), [5101, 5102], str(tmp_path), True)
    lines = [line.strip() for line in conf.splitlines()]
    assert "proxy_set_header X-Forwarded-Proto $muscle_scheme;" in lines
    assert any(line.startswith("proxy_set_header X-Scheme $muscle_scheme;") for line in lines)
    assert "https https;" in lines and "default $scheme;" in lines
    plain = lab_supervisor.nginx_config("127.0.0.1", free_port(), [5101], str(tmp_path), False)
    assert "$muscle_scheme" not in plain and "X-Forwarded-Proto $scheme;" in plain
    (tmp_path / "nginx.conf").write_text(conf)
    for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi"):
        (tmp_path / kind).mkdir(exist_ok=True)
    checked = subprocess.run(
        [nginx_bin, "-t", "-e", "stderr", "-p", str(tmp_path), "-c", str(tmp_path / "nginx.conf")],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert checked.returncode == 0, checked.stderr


@pytest.mark.timeout(300)
def test_behind_the_image_nginx_a_client_cannot_pick_its_throttled_address(nginx_bin):
    server = LabServer(
        env={
            "PANEL_NUM_PROCS": "2",
            "PANEL_BASIC_AUTH": "Lab Pass-42",
            "PANEL_COOKIE_SECRET": "cookie-secret-for-tests-0123456789abcdef",
        }
    )
    with server:
        spoof = {"X-Forwarded-For": "203.0.113.9", "X-Real-Ip": "203.0.113.9"}
        codes = []
        for _ in range(20):  # no route cookie: each would hash anywhere but for /login
            r = requests.post(
                f"{server.base_url}/login",
                data={"username": "x", "password": "wrong"},
                headers=spoof,
                timeout=30,
                allow_redirects=False,
            )
            codes.append(r.status_code)
        # as one process: five free failures, the sixth locks out (the login goes by
        # address to one process; by cookie the two took turns and each counted five)
        assert codes[:6] == [302] * 6 and codes[6:] == [429] * 14, codes
        log = server.log()
        assert "login refused for 127.0.0.1" in log and "203.0.113.9" not in log
    server.cleanup()


@pytest.mark.timeout(300)
def test_the_image_stops_when_one_of_its_servers_dies(nginx_bin):
    server = LabServer(env={"PANEL_NUM_PROCS": "2"})
    with server:
        family = _tree(server)
        backend = next(p for p in family if "lab_serve.py" in " ".join(p.cmdline()))
        backend.kill()
        assert server.proc.wait(15) == 1  # the orchestrator restarts the container
        _, alive = psutil.wait_procs(family, timeout=5)
        assert not alive, alive
        assert re.search(r"server \d \(127\.0\.0\.1:\d+\) ended", server.log())
    server.cleanup()


def test_the_health_check_lists_the_servers_of_a_running_supervisor_only(tmp_path, monkeypatch):
    # a file left by a SIGKILLed supervisor must not make a later one-process server on
    # the same port look unhealthy
    monkeypatch.setattr(lab_supervisor.tempfile, "tempdir", str(tmp_path))
    path = lab_supervisor.backends_file(5006)
    path.write_text(json.dumps({"pid": os.getpid(), "ports": [5101, 5102]}))
    assert lab_supervisor.listed_backends(5006) == [5101, 5102]
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    path.write_text(json.dumps({"pid": dead.pid, "ports": [5101, 5102]}))
    assert lab_supervisor.listed_backends(5006) == []
    path.write_text("[5101, 5102]")  # not ours
    assert lab_supervisor.listed_backends(5006) == []
