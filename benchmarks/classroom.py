"""A whole class on one server: page opens, updates under load, the old app against the new.

    .venv/bin/python benchmarks/classroom.py                      # everything, ~15 min
    .venv/bin/python benchmarks/classroom.py --apps new --class-size 60
    .venv/bin/python benchmarks/classroom.py --apps new new:2 --only class   # two processes
    .venv/bin/python benchmarks/classroom.py --only pages updates --pages 8

Servers. Each app is served by the lab image's own command (``deploy/entrypoint.py
--print-command`` with the Dockerfile's ENV, on a free loopback port), pointed at:

* ``old``: the dashboard of git ``--old-ref`` (default: main before the classroom
  rebuild), its ``app/`` and ``src/`` exported by ``git archive`` into a temporary
  directory and imported from there (``PYTHONPATH``);
* ``new``: this checkout's ``app/``;
* ``minimal``: the smallest Panel page (``classroom_minimal_app.py``: one slider, one
  Bokeh line), the floor of what a page and an update cost.

``new:2`` (or ``old:2``) is the same app served as the image serves it with
``PANEL_NUM_PROCS=2``: the entry point runs two single-process servers behind nginx,
each browser kept on one by a route cookie, which the client carries as a browser
does; ``new:2x1`` gives each of them one compute worker (``MUSCLE_DASHBOARD_PROCESSES=1``).
Its CPU and memory are those of the whole tree (servers, workers, nginx); in the CPU
split of a move, the supervisor and nginx count with the workers.

Client. :class:`LightSession` speaks the Bokeh server protocol over a websocket as
BokehJS does (GET the page, take the session token, open ``/ws``, PULL-DOC, announce
``document_ready``, send PATCH-DOC value changes), without decoding the document: it
counts bytes, and finds the sliders it moves by decoding only their own attribute
objects (``json.raw_decode`` at their position). It also plays Panel's LocationView: at
``document_ready`` it sends the address it was opened at (href, hostname, protocol,
port, where they differ from the document's), and when a patch sets the Location's
query it sets href to the address ``pushState`` would give, sending it if it differs
from the href it holds (a browser sends that change after every answer unless the
server has set it first). An update is answered when a server
patch carries the status panel's ``data-verdict`` (the dashboard rewrites it when a
result is shown); it has *settled* when the server has then been quiet for 0.3 s. A
move sends ``value`` and ``value_throttled`` in one message, as a browser does at the end
of a drag.

Scenarios (server CPU by psutil on the server process, idle CPU subtracted):

pages     page opens, one after another and interleaved across the apps (old, new,
          minimal, old, ...): server CPU and wall time per page, document size.
updates   one session per case, sequential moves of lambda_M and chi_BM at N = 17
          and N = 200 (each to a value not reached before: every move is solved), and
          of N (17 <-> 1000): server CPU per move, latency, bytes and PATCH-DOC
          messages sent per update (every server patch until it settles).
updates_paired  the same cases with the apps (minimal left out) served at once, every
          move made on each app in turn (order alternating) and to the same value.
drags     the apps (minimal left out) served at once, one session each; ``--drags``
          2-s drags of lambda_M at N = 17 over 0.8-1.5 and back, on each app in turn:
          the slider's value alone at 60 moves a second (as BokehJS sends while the hand
          moves), then its release (value_throttled): server CPU and messages per drag.
rate      ``--rate-sessions`` sessions moving lambda_M back to back for ``--rate-seconds``:
          answered updates per second of one process, server CPU per update (server
          process and worker processes apart), the share of moves to a setting reached
          before (answered from the server's caches).
rate_fresh  the same, lambda_M and chi_BM moved in turn, every move to a setting not
          reached before (every move solved).
class     ``--class-size`` students arriving at uniformly random moments over
          ``--arrival-seconds``, each then moving lambda_M or chi_BM every 2-4 s
          (uniform) until ``--after-seconds`` after the last page is open: time to an
          interactive page (GET to document pulled), update latency p50/p95/max
          during arrivals and after, ``/liveness`` latency (polled every 0.5 s),
          RSS per session, server CPU.

Results: a table on stdout, JSON in ``benchmarks/results/classroom.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import platform
import re
import secrets
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import psutil

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE / "load"))

from harness import free_port, image_environment, read_dockerfile  # noqa: E402

RESULTS = HERE / "results"
#: main before the classroom rebuild (issue 8): the app the issue measured
OLD_APP_REF = "0a4a023"
MINIMAL_APP = HERE / "classroom_minimal_app.py"
MB = 1024 * 1024
_TOKEN = re.compile(r'"token":"([^"]+)"')
_SLIDER = re.compile(r'"name":"Slider","id":"([^"]+)","attributes":')
_LOCATION = re.compile(r'"name":"panel.models.location.Location","id":"([^"]+)","attributes":')
_VERDICT = "data-verdict"


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def stats(values: list[float]) -> dict[str, Any]:
    return {
        "n": len(values),
        "p50": _r(pct(values, 50)),
        "p95": _r(pct(values, 95)),
        "max": _r(max(values) if values else None),
    }


# ------------------------------------------------------------------------------ servers


class Server:
    """One app served by the image's command on a free loopback port."""

    def __init__(
        self,
        name: str,
        app: Path,
        pythonpath: Path | None = None,
        deploy: Path | None = None,
        procs: int = 1,
    ) -> None:
        self.name = name
        self.app = app
        self.procs = procs
        self.port = free_port()
        self.app_path = "/" + (app.stem if app.is_file() else app.name)
        df = read_dockerfile()
        self.env = image_environment(
            df,
            {
                "PANEL_PORT": str(self.port),
                "PANEL_ADDRESS": "127.0.0.1",
                "PANEL_ALLOW_WEBSOCKET_ORIGIN": f"127.0.0.1:{self.port}",
                "OPENBLAS_NUM_THREADS": "1",
                # the entry point makes one when it runs the server; --print-command
                # leaves secrets out
                "BOKEH_SECRET_KEY": secrets.token_urlsafe(32),
                # > 1: that many single-process servers behind nginx, each browser kept
                # on one of them by a route cookie (deploy/lab_supervisor.py)
                "PANEL_NUM_PROCS": str(procs),
            },
        )
        if pythonpath is not None:
            self.env["PYTHONPATH"] = str(pythonpath)
        deploy = deploy if deploy is not None else REPO / "deploy"
        self.deploy = deploy
        printed = json.loads(
            subprocess.run(
                [sys.executable, str(deploy / "entrypoint.py"), "--print-command"],
                env=self.env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        )
        app_dir = str(deploy.parent / "app")
        if procs > 1:
            # the entry point itself, as the image runs it (PID 1: the servers and nginx
            # under deploy/lab_supervisor.py); it serves the app beside its deploy/
            if len(printed["servers"]) != procs or app.resolve() != Path(app_dir).resolve():
                raise ValueError(f"{name}: {procs} processes serve {app_dir} only")
            self.argv = [sys.executable, str(deploy / "entrypoint.py")]
        else:
            self.argv = [str(app) if a == app_dir else a for a in printed["argv"]]
            # as the entry point does: the PANEL_ settings it turned into flags are dropped
            self.env = {k: v for k, v in self.env.items() if not k.startswith("PANEL_")}
        self.proc: subprocess.Popen[bytes] | None = None
        self._backends: list[psutil.Process] = []
        self._log = tempfile.NamedTemporaryFile(prefix=f"classroom-{name}-", suffix=".log")

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 180.0) -> None:
        self.proc = subprocess.Popen(
            self.argv, env=self.env, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO
        )
        deadline = time.monotonic() + timeout
        import urllib.request

        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.name}: server exited:\n{self.log()[-3000:]}")
            with contextlib.suppress(OSError):
                with urllib.request.urlopen(self.base + "/liveness", timeout=2) as r:
                    if r.status == 200:
                        self.ps = psutil.Process(self.proc.pid)
                        return
            time.sleep(0.25)
        raise RuntimeError(f"{self.name}: not live after {timeout} s")

    def stop(self) -> None:
        if self._log.closed:
            return
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._log.close()

    def log(self) -> str:
        self._log.flush()
        return Path(self._log.name).read_text(encoding="utf-8", errors="replace")

    def cpu(self) -> float:
        """CPU seconds of the server and its worker processes so far, to the nanosecond
        where Linux says so.

        psutil's process times count in clock ticks (10 ms), too coarse for one update;
        the scheduler's per-thread run time (/proc/PID/task/*/schedstat, ns) is summed
        instead, over the server and its children (the dashboard's compute workers).
        """
        return sum(self.cpu_split())

    def cpu_split(self) -> tuple[float, float]:
        """CPU seconds so far of (the server processes, the rest: compute workers, and
        with several processes the supervisor and nginx)."""
        split = [0.0, 0.0]
        servers = {p.pid for p in self.backends()}
        for proc in self._processes():
            k = 0 if proc.pid in servers else 1
            try:
                for task in os.scandir(f"/proc/{proc.pid}/task"):
                    with open(f"{task.path}/schedstat") as fh:
                        split[k] += int(fh.read().split()[0]) / 1e9
            except OSError:
                with contextlib.suppress(psutil.NoSuchProcess):
                    t = proc.cpu_times()
                    split[k] += t.user + t.system
        return split[0], split[1]

    def backends(self) -> list[psutil.Process]:
        """The processes that build pages: the server, or the supervisor's servers."""
        if self.procs == 1:
            return [self.ps]
        if len(self._backends) != self.procs:
            found = []
            for child in self.ps.children():
                with contextlib.suppress(psutil.Error):  # e.g. an nginx worker ending
                    if any("lab_serve.py" in a for a in child.cmdline()):
                        found.append(child)
            self._backends = found
        return self._backends

    def _processes(self) -> list[psutil.Process]:
        try:
            return [self.ps, *self.ps.children(recursive=True)]
        except psutil.NoSuchProcess:
            return [self.ps]

    def rss(self) -> int:
        """Resident memory of the server and its worker processes."""
        total = 0
        for proc in self._processes():
            with contextlib.suppress(psutil.NoSuchProcess):
                total += int(proc.memory_info().rss)
        return total

    def idle_rate(self, seconds: float = 2.0, wait: float = 30.0) -> float:
        """The idle CPU rate (cores), once the server is quiet: after a first page it
        starts its worker processes (imports, a first run: a second or more of CPU),
        which must not count as idle. Windows of ``seconds`` until one is below 2 % of
        a core, or the lowest after ``wait`` s."""
        deadline = time.monotonic() + wait
        best = float("inf")
        while True:
            c0, t0 = self.cpu(), time.perf_counter()
            time.sleep(seconds)
            best = min(best, (self.cpu() - c0) / (time.perf_counter() - t0))
            if best < 0.02 or time.monotonic() > deadline:
                return best


def _workers(proc: psutil.Process) -> list[psutil.Process]:
    """The dashboard's compute workers among ``proc``'s children (spawned by
    multiprocessing; its liveness gate and resource tracker are children too)."""
    found = []
    for child in proc.children():
        with contextlib.suppress(psutil.Error):
            if any("spawn_main" in a for a in child.cmdline()):
                found.append(child)
    return found


async def warm_up(server: Server, tries: int = 32) -> None:
    """A page on each of the server's processes, so that the class finds every one with
    its compute workers started. Behind nginx a page lands on a process by its route
    cookie, a new random one each time: pages until every process has its workers."""
    raw = server.env.get("MUSCLE_DASHBOARD_PROCESSES", "").strip()
    expected = int(raw) if raw else (2 if len(os.sched_getaffinity(0)) >= 2 else 1)
    for _ in range(tries):
        warm = LightSession(server.base, server.app_path)
        await warm.open()
        await warm.close()
        if server.procs == 1 or all(len(_workers(proc)) >= expected for proc in server.backends()):
            break
    else:
        raise RuntimeError(f"{server.name}: {tries} pages did not reach every process")
    await asyncio.sleep(1.0)
    server.idle_rate()  # until the workers' start (imports, a first run) is over


def export_old_app(ref: str, into: Path) -> Path:
    """``git archive REF app src deploy`` into ``into``; returns it (app/, src/ and the lab
    server's deploy/ inside: the old app is served by its own lab server)."""
    archive = subprocess.run(
        ["git", "archive", ref, "app", "src", "deploy"], cwd=REPO, capture_output=True, check=True
    ).stdout
    into.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


# ------------------------------------------------------------------------------- client


@dataclass
class Slider:
    id: str
    start: float
    end: float
    step: float
    value: float


@dataclass
class Update:
    sent: float  # perf_counter
    latency: float | None  # send -> the patch with the new status
    settled: float | None  # send -> the last patch before 0.3 s of quiet
    bytes: int = 0
    messages: int = 0


class LightSession:
    """A Bokeh-protocol client that does not decode the document."""

    def __init__(self, base: str, app_path: str, query: str = "") -> None:
        self.base, self.app_path, self.query = base, app_path, query
        self.sliders: list[Slider] = []
        self.doc_bytes = 0
        self.open_seconds: float | None = None
        self._ws: Any = None
        self._inbox: asyncio.Queue[tuple[float, int, bool]] = asyncio.Queue()
        self._reader: asyncio.Task[None] | None = None
        self._location: dict[str, str] = {}  # the Location model's id and address parts
        self._sending = asyncio.Lock()
        #: href messages sent back, as a browser's LocationView does
        self.echoes = 0

    async def _message(self) -> tuple[dict[str, Any], str, int]:
        """One Bokeh message: (header, content text, bytes on the wire)."""
        header_text = await self._ws.read_message()
        if header_text is None:
            raise ConnectionError("closed by the server")
        header = json.loads(header_text)
        _meta = await self._ws.read_message()
        content = await self._ws.read_message()
        size = len(header_text) + len(_meta) + len(content)
        for _ in range(2 * int(header.get("num_buffers", 0))):
            size += len(await self._ws.read_message())
        return header, content, size

    async def _send(self, msgtype: str, content: dict[str, Any]) -> None:
        header = json.dumps({"msgid": uuid.uuid4().hex, "msgtype": msgtype})
        async with self._sending:  # a move and an href echo must not interleave frames
            for frame in (header, "{}", json.dumps(content)):
                await self._ws.write_message(frame)

    async def open(self, timeout: float = 300.0) -> None:
        from tornado.httpclient import AsyncHTTPClient, HTTPRequest
        from tornado.websocket import websocket_connect

        t0 = time.perf_counter()
        page = await AsyncHTTPClient(max_clients=1000).fetch(
            HTTPRequest(
                self.base + self.app_path + self.query,
                connect_timeout=timeout,
                request_timeout=timeout,
            )
        )
        token = _TOKEN.search(page.body.decode("utf-8", "replace"))
        if token is None:
            raise RuntimeError("no session token in the page")
        # as a browser does: the page's cookies go with its websocket (behind the lab's
        # nginx, the route cookie keeps both on one process)
        cookies = "; ".join(c.split(";", 1)[0] for c in page.headers.get_list("Set-Cookie"))
        ws = "ws" + self.base[4:] + self.app_path + "/ws"
        self._ws = await websocket_connect(
            HTTPRequest(
                ws, request_timeout=timeout, headers={"Cookie": cookies} if cookies else None
            ),
            subprotocols=["bokeh", token[1]],
        )
        # as browsers do: a Bokeh message is three frames, and with Nagle's algorithm the
        # second waits for the server's delayed acknowledgement (40 ms on Linux) of the first
        self._ws.stream.set_nodelay(True)
        header, _, _ = await asyncio.wait_for(self._message(), timeout)
        assert header["msgtype"] == "ACK", header
        await self._send("PULL-DOC-REQ", {})
        while True:
            header, content, size = await asyncio.wait_for(self._message(), timeout)
            if header["msgtype"] == "PULL-DOC-REPLY":
                break
        self.doc_bytes = size
        dec = json.JSONDecoder()
        for m in _SLIDER.finditer(content):
            attrs, _ = dec.raw_decode(content, m.end())
            if attrs.get("disabled") or not attrs.get("visible", True):
                continue
            self.sliders.append(
                Slider(m[1], attrs["start"], attrs["end"], attrs.get("step", 1), attrs["value"])
            )
        self._reader = asyncio.create_task(self._read_loop())
        ready = {"type": "event", "name": "document_ready", "values": {}}
        events = [{"kind": "MessageSent", "msg_type": "bokeh_event", "msg_data": ready}]
        events += self._location_opened(content, dec)
        await self._send("PATCH-DOC", {"events": events})
        self.open_seconds = time.perf_counter() - t0

    def _location_opened(self, content: str, dec: json.JSONDecoder) -> list[dict[str, Any]]:
        """The Location's state, and the changes a browser sends when its view starts
        (the address it was opened at, where it differs from the document's)."""
        m = _LOCATION.search(content)
        if m is None:
            return []
        attrs, _ = dec.raw_decode(content, m.end())
        parts = urlsplit(self.base + self.app_path + self.query)
        shown = {
            "href": parts.geturl(),
            "hostname": parts.hostname or "",
            "protocol": parts.scheme + ":",
            "port": str(parts.port or ""),
        }
        loc = {k: str(attrs.get(k, "")) for k in ("href", "pathname", "search", "hash")}
        loc["id"], loc["origin"] = m[1], f"{parts.scheme}://{parts.netloc}"
        self._location = loc
        changed = {k: v for k, v in shown.items() if str(attrs.get(k, "")) != v}
        loc["href"] = shown["href"]
        return [
            {"kind": "ModelChanged", "model": {"id": m[1]}, "attr": k, "new": v}
            for k, v in changed.items()
        ]

    async def _follow_location(self, content: str) -> None:
        """A patch's Location changes, applied in order as BokehJS does; a new query is
        followed by LocationView's ``pushState`` and its href, sent if it changed."""
        loc = self._location
        for e in json.loads(content).get("events", []):
            if e.get("kind") != "ModelChanged" or e.get("model", {}).get("id") != loc["id"]:
                continue
            attr = e.get("attr")
            if attr in ("href", "pathname", "search", "hash"):
                loc[attr] = str(e.get("new") or "")
            if attr in ("pathname", "search", "hash"):
                href = loc["origin"] + loc["pathname"] + loc["search"] + loc["hash"]
                if href != loc["href"]:
                    loc["href"] = href
                    self.echoes += 1
                    echo = {"kind": "ModelChanged", "model": {"id": loc["id"]}}
                    echo |= {"attr": "href", "new": href}
                    await self._send("PATCH-DOC", {"events": [echo]})

    async def _read_loop(self) -> None:
        with contextlib.suppress(ConnectionError, asyncio.CancelledError, Exception):
            while True:
                header, content, size = await self._message()
                if header["msgtype"] == "PATCH-DOC":
                    self._inbox.put_nowait((time.perf_counter(), size, _VERDICT in content))
                    if self._location and self._location["id"] in content:
                        await self._follow_location(content)

    def slider(self, start: float, end: float) -> Slider:
        """The slider spanning [start, end] (lambda_M: 0.5-1.7, chi_BM: 0-0.01, N: 3-1000)."""
        for s in self.sliders:
            if abs(s.start - start) < 1e-12 and abs(s.end - end) < 1e-12:
                return s
        raise LookupError(f"no slider on [{start}, {end}] among {self.sliders}")

    async def move(
        self, slider: Slider, value: float, timeout: float = 120.0, settle: float = 0.3
    ) -> Update:
        while not self._inbox.empty():
            self._inbox.get_nowait()
        events = [
            {"kind": "ModelChanged", "model": {"id": slider.id}, "attr": attr, "new": value}
            for attr in ("value", "value_throttled")
        ]
        sent = time.perf_counter()
        await self._send("PATCH-DOC", {"events": events})
        slider.value = value
        up = Update(sent, None, None)
        deadline = sent + timeout
        last = None
        while True:
            wait = deadline - time.perf_counter()
            if up.latency is not None:
                wait = min(wait, settle)
            if wait <= 0:
                break
            try:
                t, size, answer = await asyncio.wait_for(self._inbox.get(), wait)
            except TimeoutError:
                break
            up.bytes += size
            up.messages += 1
            last = t
            if answer and up.latency is None:
                up.latency = t - sent
        if up.latency is not None and last is not None:
            up.settled = last - sent
        return up

    async def close(self) -> None:
        if self._ws is not None:
            self._ws.close()
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(BaseException):
                await self._reader


def on_grid(
    s: Slider, rng: np.random.Generator, new: Callable[[float], bool] | None = None
) -> float:
    """A random value on the slider's grid, not the current one (and, with ``new``, one
    for which ``new(value)`` holds: a setting the server has not seen)."""
    n = round((s.end - s.start) / s.step)
    for _ in range(100_000):
        v = round(s.start + s.step * int(rng.integers(0, n + 1)), 10)
        if abs(v - s.value) > s.step / 2 and (new is None or new(v)):
            return v
    raise LookupError(f"no value left on the grid of {s}")


LAMBDA = (0.5, 1.7)
CHI = (0.0, 0.01)
SEGMENTS = (3.0, 1000.0)


# ---------------------------------------------------------------------------- scenarios


async def measure_page(server: Server, idle: float, quiet: float) -> dict[str, Any]:
    c0, t0 = server.cpu(), time.perf_counter()
    s = LightSession(server.base, server.app_path)
    await s.open()
    await asyncio.sleep(quiet)  # onload callbacks run after document_ready
    cpu = server.cpu() - c0 - idle * (time.perf_counter() - t0)
    wall = s.open_seconds
    await s.close()
    return {"cpu_s": cpu, "wall_s": wall, "doc_kB": s.doc_bytes / 1e3}


async def scenario_pages(servers: list[Server], pages: int, quiet: float) -> dict[str, Any]:
    """Page opens interleaved across the servers, after one warm-up page each."""
    idle = {}
    for srv in servers:
        await warm_up(srv)  # first pages: imports, caches, every process's workers
        idle[srv.name] = srv.idle_rate()
    rows: dict[str, list[dict[str, Any]]] = {s.name: [] for s in servers}
    for _ in range(pages):
        for srv in servers:
            rows[srv.name].append(await measure_page(srv, idle[srv.name], quiet))
            await asyncio.sleep(0.2)
    out = {}
    for name, rs in rows.items():
        cpu = [r["cpu_s"] for r in rs]
        out[name] = {
            "pages": len(rs),
            "server_cpu_s_p50": _r(statistics.median(cpu)),
            "server_cpu_s_min": _r(min(cpu)),
            "server_cpu_s_max": _r(max(cpu)),
            "wall_s_p50": _r(statistics.median(r["wall_s"] for r in rs)),
            "document_kB": _r(statistics.median(r["doc_kB"] for r in rs), 1),
            "idle_cpu_percent": _r(100 * idle[name], 2),
        }
    return out


#: the cases of a move's cost: (label, query, slider span)
UPDATE_PLAN = (
    ("lambda_m, N = 17", "", LAMBDA),
    ("chi_bm, N = 17", "", CHI),
    ("lambda_m, N = 200", "?segments=200", LAMBDA),
    ("chi_bm, N = 200", "?segments=200", CHI),
    ("lambda_m, N = 1000", "?segments=1000", LAMBDA),
)


async def scenario_updates(server: Server, moves: int, seed: int) -> dict[str, Any]:
    """Sequential moves, one session per case: server CPU, latency and bytes per move."""
    rng = np.random.default_rng(seed)
    cases: dict[str, Any] = {}
    plan = list(UPDATE_PLAN)
    if server.name == "minimal":
        plan = [("slope", "", (0.0, 2.0))]
    for label, query, span in plan:
        log(f"  {server.name}: {label}")
        s = LightSession(server.base, server.app_path, query)
        await s.open()
        await asyncio.sleep(1.5)  # a first page of other settings computes after opening
        idle = server.idle_rate(1.0)
        slider = s.slider(*span)
        ups, cpus, parts = [], [], []
        seen = {slider.value}  # every move a setting the server has not computed
        for _ in range(moves):
            c0 = server.cpu_split()
            value = on_grid(slider, rng, lambda v, seen=seen: v not in seen)
            seen.add(value)
            up = await s.move(slider, value)
            dt = time.perf_counter() - up.sent
            c1 = server.cpu_split()
            cpus.append(sum(c1) - sum(c0) - idle * dt)
            parts.append((c1[0] - c0[0], c1[1] - c0[1]))
            ups.append(up)
        cases[label] = _update_summary(ups, cpus)
        # where it goes (idle not subtracted): the server process, the compute workers
        cases[label]["server_process_ms_p50"] = _r(1e3 * statistics.median(p[0] for p in parts), 2)
        cases[label]["workers_ms_p50"] = _r(1e3 * statistics.median(p[1] for p in parts), 2)
        await s.close()
    if server.name != "minimal":
        # a move of N: 17 -> 1000 and back, alternately
        s = LightSession(server.base, server.app_path)
        await s.open()
        await asyncio.sleep(1.0)
        idle = server.idle_rate(1.0)
        slider = s.slider(*SEGMENTS)
        ups, cpus = [], []
        for k in range(max(2, moves // 2)):
            c0 = server.cpu()
            up = await s.move(slider, 1000.0 if k % 2 == 0 else 17.0)
            cpus.append(server.cpu() - c0 - idle * (time.perf_counter() - up.sent))
            ups.append(up)
        cases["N 17 <-> 1000"] = _update_summary(ups, cpus)
        cases["N 17 -> 1000"] = _update_summary(ups[0::2], cpus[0::2])
        await s.close()
    return cases


async def scenario_updates_paired(servers: list[Server], moves: int, seed: int) -> dict[str, Any]:
    """The ``updates`` cases with every app served at once and their moves interleaved
    (app order alternating by move), each app moved to the same values: a paired
    comparison, in which an hour's load and the order of the apps weigh on both alike.
    Per app and case as ``updates``; with two apps, also the median of the per-move
    differences of server CPU (second minus first)."""
    rng = np.random.default_rng(seed)
    out: dict[str, dict[str, Any]] = {srv.name: {} for srv in servers}
    for label, query, span in UPDATE_PLAN:
        log(f"  paired: {label}")
        sessions = [LightSession(srv.base, srv.app_path, query) for srv in servers]
        for s in sessions:
            await s.open()
        await asyncio.sleep(1.5)  # a first page of other settings computes after opening
        idle = [srv.idle_rate(1.0) for srv in servers]
        sliders = [s.slider(*span) for s in sessions]
        seen = {sliders[0].value}
        rows: list[list[tuple[Update, float, tuple[float, float]]]] = [[] for _ in servers]
        for k in range(moves):
            value = on_grid(sliders[0], rng, lambda v, seen=seen: v not in seen)
            seen.add(value)
            order = list(range(len(servers)))
            if k % 2:
                order.reverse()
            for i in order:
                srv, s, slider = servers[i], sessions[i], sliders[i]
                c0 = srv.cpu_split()
                up = await s.move(slider, value)
                dt = time.perf_counter() - up.sent
                c1 = srv.cpu_split()
                cpu = sum(c1) - sum(c0) - idle[i] * dt
                rows[i].append((up, cpu, (c1[0] - c0[0], c1[1] - c0[1])))
        for srv, rs in zip(servers, rows, strict=True):
            case = _update_summary([r[0] for r in rs], [r[1] for r in rs])
            case["server_process_ms_p50"] = _r(1e3 * statistics.median(r[2][0] for r in rs), 2)
            case["workers_ms_p50"] = _r(1e3 * statistics.median(r[2][1] for r in rs), 2)
            out[srv.name][label] = case
        if len(servers) == 2:
            diff = [b[1] - a[1] for a, b in zip(rows[0], rows[1], strict=True)]
            out[servers[1].name][label]["paired_cpu_ms_minus_first_p50"] = _r(
                1e3 * statistics.median(diff), 2
            )
        for s in sessions:
            await s.close()
    return out


async def _drag(s: LightSession, slider: Slider, lo: float, hi: float) -> int:
    """One 2-s drag from ``lo`` to ``hi`` at 60 moves a second, then the release; the
    messages the server sent until 1.5 s after it."""
    moves, rate = 120, 60.0
    while not s._inbox.empty():
        s._inbox.get_nowait()
    t0 = time.perf_counter()
    value = lo
    for k in range(moves):
        value = round(lo + (hi - lo) * (k + 1) / moves, 4)
        event = {"kind": "ModelChanged", "model": {"id": slider.id}, "attr": "value"}
        await s._send("PATCH-DOC", {"events": [event | {"new": value}]})
        await asyncio.sleep(max(0.0, t0 + (k + 1) / rate - time.perf_counter()))
    event = {"kind": "ModelChanged", "model": {"id": slider.id}, "attr": "value_throttled"}
    await s._send("PATCH-DOC", {"events": [event | {"new": value}]})
    slider.value = value
    await asyncio.sleep(1.5)
    sent = 0
    while not s._inbox.empty():
        s._inbox.get_nowait()
        sent += 1
    return sent


async def scenario_drags(servers: list[Server], drags: int) -> dict[str, Any]:
    """Drags of lambda_M, the apps in turn (order alternating): CPU and messages a drag."""
    sessions = [LightSession(srv.base, srv.app_path) for srv in servers]
    for s in sessions:
        await s.open()
    await asyncio.sleep(1.5)
    idle = [srv.idle_rate(1.0) for srv in servers]
    rows: list[list[tuple[float, int]]] = [[] for _ in servers]
    for k in range(drags):
        lo, hi = (0.8, 1.5) if k % 2 == 0 else (1.5, 0.8)
        lo, hi = lo + 0.0003 * k, hi + 0.0003 * k  # new settings each drag
        order = list(range(len(servers)))
        if k % 2:
            order.reverse()
        for i in order:
            srv, s = servers[i], sessions[i]
            c0, t0 = srv.cpu(), time.perf_counter()
            sent = await _drag(s, s.slider(*LAMBDA), lo, hi)
            cpu = srv.cpu() - c0 - idle[i] * (time.perf_counter() - t0)
            rows[i].append((cpu, sent))
    for s in sessions:
        await s.close()
    return {
        srv.name: {
            "drags": len(rs),
            "moves_per_drag": 120,
            "server_cpu_s_per_drag_p50": _r(statistics.median(r[0] for r in rs)),
            "messages_per_drag_p50": statistics.median(r[1] for r in rs),
        }
        for srv, rs in zip(servers, rows, strict=True)
    }


def _update_summary(ups: list[Update], cpus: list[float]) -> dict[str, Any]:
    done = [u for u in ups if u.latency is not None]
    return {
        "moves": len(ups),
        "answered": len(done),
        "server_cpu_ms_p50": _r(1e3 * statistics.median(cpus), 2),
        "server_cpu_ms_min": _r(1e3 * min(cpus), 2),
        "latency_s": stats([u.latency for u in done]),
        "settled_s_p50": _r(pct([u.settled for u in done if u.settled is not None], 50)),
        "bytes_kB_p50": _r(statistics.median(u.bytes for u in ups) / 1e3, 1),
        "bytes_kB_max": _r(max(u.bytes for u in ups) / 1e3, 1),
        "patch_messages_p50": _r(statistics.median(u.messages for u in ups), 1),
    }


async def scenario_rate(
    server: Server, sessions: int, seconds: float, seed: int, fresh: bool = False
) -> dict[str, Any]:
    """Back-to-back moves from several sessions: answered updates per second.

    As the issue states it, lambda_M moves to random values of its slider's grid (121
    values): after a while most settings have been computed before, and the server
    answers those from its caches (``repeats``: the share of moves to a setting some
    session had already reached). ``fresh``: lambda_M and chi_BM moved in turn, each
    move to a setting (lambda_M, chi_BM) no session has reached before, so every move
    is solved anew: the rate of new settings.
    """
    rng = np.random.default_rng(seed)
    clients = [LightSession(server.base, server.app_path) for _ in range(sessions)]
    for c in clients:
        await c.open()
    await asyncio.sleep(1.0)
    minimal = server.name == "minimal"
    fresh = fresh and not minimal  # one slider of 201 values: no fresh variant
    done: list[Update] = []
    seen: set[tuple[float, ...]] = set()
    repeats = 0
    stop = time.perf_counter() + seconds
    (s0, w0), t0 = server.cpu_split(), time.perf_counter()

    async def user(c: LightSession) -> None:
        nonlocal repeats
        spans = [(0.0, 2.0)] if minimal else [LAMBDA, CHI] if fresh else [LAMBDA]
        sliders = [c.slider(*span) for span in spans]
        k = 0
        while time.perf_counter() < stop:
            slider = sliders[k % len(sliders)]
            k += 1

            def state(v: float, slider: Slider = slider) -> tuple[float, ...]:
                return tuple(v if s is slider else s.value for s in sliders)

            seen.add(state(slider.value))
            value = on_grid(slider, rng, (lambda v: state(v) not in seen) if fresh else None)
            repeats += state(value) in seen
            seen.add(state(value))
            up = await c.move(slider, value, timeout=30.0, settle=0.0)
            if up.latency is not None:
                done.append(up)

    await asyncio.gather(*(user(c) for c in clients))
    wall = time.perf_counter() - t0
    s1, w1 = server.cpu_split()
    cpu, n = (s1 - s0) + (w1 - w0), max(len(done), 1)
    for c in clients:
        await c.close()
    return {
        "sessions": sessions,
        "moves": "lambda_M and chi_BM, new settings only" if fresh else "lambda_M",
        "seconds": _r(wall, 2),
        "answered": len(done),
        "repeats": _r(repeats / n, 3),
        "updates_per_s": _r(len(done) / wall, 2),
        "server_cpu_per_update_ms": _r(1e3 * cpu / n, 2),
        "server_process_cpu_per_update_ms": _r(1e3 * (s1 - s0) / n, 2),
        "worker_cpu_per_update_ms": _r(1e3 * (w1 - w0) / n, 2),
        "server_cpu_percent": _r(100 * cpu / wall, 1),
        "load_average": [round(x, 2) for x in psutil.getloadavg()],
        "latency_s": stats([u.latency for u in done]),
        "href_echoes_per_update": _r(sum(c.echoes for c in clients) / n, 2),
    }


async def scenario_class(
    server: Server, size: int, arrival: float, after: float, seed: int
) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    arrivals = np.sort(rng.uniform(0.0, arrival, size))
    await asyncio.sleep(1.0)
    rss0, c0 = server.rss(), server.cpu()
    t0 = time.perf_counter()
    opened: list[float] = []
    timeline: list[tuple[float, float]] = []  # (arrival, seconds to interactive)
    failures: list[str] = []
    updates: list[tuple[float, Update]] = []
    liveness: list[float] = []
    all_open = asyncio.Event()
    end_at: list[float] = []
    sessions: list[LightSession] = []

    async def probe() -> None:
        from tornado.httpclient import AsyncHTTPClient, HTTPRequest

        client = AsyncHTTPClient(max_clients=1000)
        while not end_at or time.perf_counter() < end_at[0]:
            t = time.perf_counter()
            try:
                await client.fetch(
                    HTTPRequest(server.base + "/liveness", request_timeout=30), raise_error=True
                )
                liveness.append(time.perf_counter() - t)
            except Exception:
                liveness.append(30.0)
            await asyncio.sleep(max(0.0, 0.5 - (time.perf_counter() - t)))

    async def student(k: int) -> None:
        await asyncio.sleep(max(0.0, t0 + float(arrivals[k]) - time.perf_counter()))
        s = LightSession(server.base, server.app_path)
        sessions.append(s)
        try:
            await s.open()
        except Exception as exc:
            failures.append(f"open: {type(exc).__name__}: {exc}")
            opened.append(float("nan"))
            if len(opened) == size:
                all_open.set()
            return
        opened.append(s.open_seconds or float("nan"))
        timeline.append((float(arrivals[k]), s.open_seconds or float("nan")))
        if len(opened) == size:
            all_open.set()
        span = (0.0, 2.0) if server.name == "minimal" else None
        me = np.random.default_rng(seed * 1000 + k)
        while True:
            await asyncio.sleep(float(me.uniform(2.0, 4.0)))
            if end_at and time.perf_counter() >= end_at[0]:
                return
            pick = span or (LAMBDA if me.random() < 0.5 else CHI)
            slider = s.slider(*pick)
            up = await s.move(slider, on_grid(slider, me), timeout=120.0, settle=0.0)
            updates.append((up.sent - t0, up))

    live = asyncio.create_task(probe())
    tasks = [asyncio.create_task(student(k)) for k in range(size)]
    await all_open.wait()
    t_open = time.perf_counter() - t0
    rss_open = server.rss()
    end_at.append(time.perf_counter() + after)
    await asyncio.gather(*tasks)
    await live
    cpu = server.cpu() - c0
    boundary = max(arrival, t_open)
    during = [u.latency for t, u in updates if t < boundary and u.latency is not None]
    later = [u.latency for t, u in updates if t >= boundary and u.latency is not None]
    unanswered = sum(1 for _, u in updates if u.latency is None)
    for s in sessions:
        await s.close()
    good = [x for x in opened if x == x]
    return {
        "students": size,
        "arrival_s": arrival,
        "all_open_after_s": _r(t_open, 2),
        "open_failures": failures[:5],
        "page_interactive_s": stats(good),
        "pages_within_3s": sum(1 for x in good if x <= 3.0),
        "slowest_pages": [
            {"arrived_s": _r(t, 2), "interactive_s": _r(x, 3)}
            for t, x in sorted(timeline, key=lambda p: -p[1] if p[1] == p[1] else 0.0)[:5]
        ],
        "updates_during_arrivals": stats(during),
        "updates_after": stats(later),
        "updates_unanswered": unanswered,
        "liveness_s": stats(liveness),
        "rss_before_MB": _r(rss0 / MB, 1),
        "rss_all_open_MB": _r(rss_open / MB, 1),
        "rss_per_session_MB": _r((rss_open - rss0) / MB / size, 2),
        "server_cpu_s": _r(cpu, 1),
        "server_cpu_percent": _r(100 * cpu / (time.perf_counter() - t0), 1),
        "processes": server.procs,
    }


# --------------------------------------------------------------------------------- main


def _machine() -> dict[str, Any]:
    import bokeh
    import panel

    return {
        "cpus": os.cpu_count(),
        "load_average": [round(x, 2) for x in psutil.getloadavg()],
        "python": platform.python_version(),
        "panel": panel.__version__,
        "bokeh": bokeh.__version__,
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        ).stdout.strip(),
        "dirty": bool(
            subprocess.run(
                ["git", "status", "--porcelain", "app", "src"],
                cwd=REPO,
                capture_output=True,
                text=True,
            ).stdout.strip()
        ),
    }


def _print(doc: dict[str, Any]) -> None:
    print(json.dumps(doc, indent=1), flush=True)


def log(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def _renewed(srv: Server) -> Server:
    """A fresh server of the same app and settings (a new process, a new port)."""
    path = srv.env.get("PYTHONPATH")
    workers = srv.env.get("MUSCLE_DASHBOARD_PROCESSES")
    new = Server(srv.name, srv.app, Path(path) if path else None, srv.deploy, srv.procs)
    if workers is not None:
        new.env["MUSCLE_DASHBOARD_PROCESSES"] = workers
    return new


@contextlib.asynccontextmanager
async def _served_at_once(
    servers: dict[str, Server], *, warm_all: bool
) -> AsyncIterator[list[Server]]:
    """The apps but the smallest page, each on a fresh server, all served at once (the
    paired scenarios); warmed up (every one, or those of several processes, whose
    other processes a first page leaves cold), stopped after."""
    for name in servers:
        servers[name] = _renewed(servers[name])
    paired = [srv for name, srv in servers.items() if not name.startswith("minimal")]
    try:
        for srv in paired:
            srv.start()
            if warm_all or srv.procs > 1:
                await warm_up(srv)
        yield paired
    finally:
        for srv in paired:
            srv.stop()


async def run(a: argparse.Namespace) -> dict[str, Any]:
    tmp = tempfile.TemporaryDirectory(prefix="classroom-old-")
    servers: dict[str, Server] = {}
    for name in a.apps:
        # "new:2": served by two processes behind nginx (PANEL_NUM_PROCS=2); "new:2x1":
        # with one compute worker each (MUSCLE_DASHBOARD_PROCESSES=1)
        m = re.fullmatch(r"(old|new|minimal)(?::(\d+)(?:x(\d+))?)?", name)
        if m is None:
            raise SystemExit(f"--apps: {name!r} is not old, new or minimal[:PROCS[xWORKERS]]")
        kind, procs, workers = m[1], int(m[2] or 1), m[3]
        if procs < 1 or (kind == "minimal" and procs > 1):
            raise SystemExit(f"--apps: {name!r}: PROCS >= 1, and the minimal page has one")
        if kind == "old":
            old = export_old_app(a.old_ref, Path(tmp.name) / name.replace(":", "-"))
            srv = Server(name, old / "app", old / "src", old / "deploy", procs)
        elif kind == "new":
            srv = Server(name, REPO / "app", procs=procs)
        else:
            srv = Server(name, MINIMAL_APP, procs=procs)
        if workers is not None:
            srv.env["MUSCLE_DASHBOARD_PROCESSES"] = workers
        servers[name] = srv
    doc: dict[str, Any] = {
        "command": "python benchmarks/classroom.py " + " ".join(sys.argv[1:]),
        "old_ref": subprocess.run(
            ["git", "rev-parse", "--short", a.old_ref], cwd=REPO, capture_output=True, text=True
        ).stdout.strip(),
        "machine_before": _machine(),
        "results": {},
    }
    try:
        if "pages" in a.only:
            for srv in servers.values():
                srv.start()
            doc["results"]["pages"] = await scenario_pages(list(servers.values()), a.pages, a.quiet)
            _print(doc["results"]["pages"])
            for srv in servers.values():
                srv.stop()
        if "updates_paired" in a.only:
            async with _served_at_once(servers, warm_all=False) as paired:
                log("paired updates: " + ", ".join(srv.name for srv in paired))
                doc["results"]["updates_paired"] = await scenario_updates_paired(
                    paired, a.moves, a.seed
                )
            _print(doc["results"]["updates_paired"])
        if "drags" in a.only:
            async with _served_at_once(servers, warm_all=True) as paired:
                log("drags: " + ", ".join(srv.name for srv in paired))
                doc["results"]["drags"] = await scenario_drags(paired, a.drags)
            _print(doc["results"]["drags"])
        # then one app at a time, each on a fresh server (a slow run of one app must not
        # weigh on another's numbers)
        for name, srv in list(servers.items()):
            res = doc["results"].setdefault(name, {})
            for scenario in ("updates", "rate", "rate_fresh", "class"):
                if scenario not in a.only:
                    continue
                srv = servers[name] = _renewed(srv)
                srv.start()
                if srv.procs > 1 and scenario != "class":
                    await warm_up(srv)  # the class warms up itself, below
                log(f"{name}: {scenario}")
                if scenario == "updates":
                    res["updates"] = await scenario_updates(srv, a.moves, a.seed)
                elif scenario in ("rate", "rate_fresh"):
                    res[scenario] = await scenario_rate(
                        srv, a.rate_sessions, a.rate_seconds, a.seed, scenario == "rate_fresh"
                    )
                else:
                    await warm_up(srv)
                    res["class"] = await scenario_class(
                        srv, a.class_size, a.arrival_seconds, a.after_seconds, a.seed
                    )
                _print({name: {scenario: res[scenario]}})
                srv.stop()
    finally:
        for srv in servers.values():
            srv.stop()
        tmp.cleanup()
    doc["machine_after"] = _machine()
    return doc


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--apps", nargs="+", default=["old", "new", "minimal"])
    p.add_argument("--only", nargs="+", default=["pages", "updates", "rate", "rate_fresh", "class"])
    p.add_argument("--drags", type=int, default=8, help="drags per app (drags)")
    p.add_argument("--old-ref", default=OLD_APP_REF)
    p.add_argument("--pages", type=int, default=8)
    p.add_argument("--quiet", type=float, default=1.0, help="s after a page opens")
    p.add_argument("--moves", type=int, default=8)
    p.add_argument("--rate-sessions", type=int, default=8)
    p.add_argument("--rate-seconds", type=float, default=20.0)
    p.add_argument("--class-size", type=int, default=60)
    p.add_argument("--arrival-seconds", type=float, default=60.0)
    p.add_argument("--after-seconds", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default=str(RESULTS / "classroom.json"))
    a = p.parse_args(argv)
    doc = asyncio.run(run(a))
    Path(a.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
