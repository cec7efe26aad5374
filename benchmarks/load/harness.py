"""Shared by the load benchmarks and tests/deploy: run the image's command, drive sessions.

* ``read_dockerfile`` reads the Dockerfile's ``ENV`` defaults, ``ENTRYPOINT``, ``CMD``,
  ``WORKDIR``, ``COPY``, ``USER`` and ``HEALTHCHECK``; ``image_command`` maps the
  image's paths onto this checkout, so the command run here is the image's command.
* ``LabServer`` starts that command (the entry point, with the image's environment
  plus overrides) on a free loopback port, waits for ``/liveness`` and stops it.
  With ``probe=True`` it adds ``server_probe.py`` as ``--setup``: the server then
  writes Bokeh's own session counts to a file once a second.
* ``BokehSession`` is a browser-less client of the Bokeh server protocol over a
  websocket (what BokehJS does): GET the page, take the session token, open
  ``/app/ws``, pull the document, announce ``document_ready``, then change widget
  values with PATCH-DOC and time the server's answers. Tens of them run in one
  asyncio loop at a small fraction of the cost of browser pages.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import psutil

REPO = Path(__file__).resolve().parents[2]
DOCKERFILE = REPO / "Dockerfile"
PROBE = Path(__file__).resolve().parent / "server_probe.py"

# ------------------------------------------------------------------------- Dockerfile


@dataclass
class Dockerfile:
    base_images: list[str]
    env: dict[str, str]  # ENV of the final stage, in order
    workdir: str
    copies: list[tuple[list[str], str]]  # (sources, destination) of the final stage
    user: str | None
    entrypoint: list[str]
    cmd: list[str]
    healthcheck: list[str]
    healthcheck_options: dict[str, str]
    instructions: list[tuple[str, str]] = field(default_factory=list)


def _logical_lines(text: str) -> Iterable[str]:
    buf = ""
    for raw in text.splitlines():
        line = raw.rstrip()
        if not buf and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if buf and line.lstrip().startswith("#"):
            continue  # comment lines inside a continuation are dropped by Docker
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        yield (buf + line).strip()
        buf = ""
    if buf:
        yield buf.strip()


def _exec_form(value: str) -> list[str]:
    value = value.strip()
    if not value.startswith("["):
        raise ValueError(f"expected the exec (JSON) form, got shell form: {value!r}")
    form = json.loads(value)
    if not (isinstance(form, list) and all(isinstance(x, str) for x in form)):
        raise ValueError(f"not a JSON list of strings: {value!r}")
    return form


def read_dockerfile(path: Path = DOCKERFILE) -> Dockerfile:
    """Parse the instructions this project's Dockerfile uses (final stage wins)."""
    instructions = []
    for line in _logical_lines(path.read_text(encoding="utf-8")):
        word, _, rest = line.partition(" ")
        instructions.append((word.upper(), rest.strip()))
    args = {}
    bases: list[str] = []
    env: dict[str, str] = {}
    workdir = "/"
    copies: list[tuple[list[str], str]] = []
    user = None
    entrypoint: list[str] = []
    cmd: list[str] = []
    health: list[str] = []
    health_opts: dict[str, str] = {}
    for word, rest in instructions:
        if word == "ARG" and not bases:
            name, _, default = rest.partition("=")
            args[name.strip()] = default.strip()
        elif word == "FROM":
            image = rest.split()[0]
            image = re.sub(r"\$\{(\w+)\}|\$(\w+)", lambda m: args[m[1] or m[2]], image)
            bases.append(image)
            env, workdir, copies, user, entrypoint, cmd = {}, "/", [], None, [], []
            health, health_opts = [], {}
        elif word == "ENV":
            stage_env = env
            for token in shlex.split(rest):
                name, eq, value = token.partition("=")
                if not eq:
                    raise ValueError(f"ENV without '=' is not supported: {rest!r}")
                value = re.sub(
                    r"\$\{(\w+)\}|\$(\w+)",
                    lambda m, known=stage_env: known.get(m[1] or m[2], ""),
                    value,
                )
                stage_env[name] = value
        elif word == "WORKDIR":
            workdir = rest if rest.startswith("/") else f"{workdir.rstrip('/')}/{rest}"
        elif word == "COPY":
            parts = [p for p in shlex.split(rest) if not p.startswith("--")]
            if not any(p.startswith("--from") for p in shlex.split(rest)):
                dest = parts[-1]
                dest = dest if dest.startswith("/") else f"{workdir.rstrip('/')}/{dest}"
                copies.append((parts[:-1], dest))
        elif word == "USER":
            user = rest
        elif word == "ENTRYPOINT":
            entrypoint = _exec_form(rest)
        elif word == "CMD":
            cmd = _exec_form(rest)
        elif word == "HEALTHCHECK":
            opts = re.findall(r"--([\w-]+)=(\S+)", rest)
            health_opts = dict(opts)
            _, _, form = rest.partition("CMD")
            health = _exec_form(form)
    return Dockerfile(
        base_images=bases,
        env=env,
        workdir=workdir,
        copies=copies,
        user=user,
        entrypoint=entrypoint,
        cmd=cmd,
        healthcheck=health,
        healthcheck_options=health_opts,
        instructions=instructions,
    )


def map_image_path(df: Dockerfile, arg: str) -> str:
    """A path inside the image -> the same file in this checkout, via the COPY lines."""
    if not arg.startswith("/"):
        return arg
    for sources, dest in df.copies:
        dest_dir = dest.rstrip("/")
        for src in sources:
            src = src.rstrip("/")
            # Docker: a directory's contents go into dest; a file goes into dest/ or to dest.
            is_dir = (REPO / src).is_dir()
            into = dest.endswith("/") and not is_dir
            target = f"{dest_dir}/{Path(src).name}" if into else dest_dir
            if arg == target or arg.startswith(target + "/"):
                local = REPO / src / os.path.relpath(arg, target)
                return str(local.resolve())
    return arg


def image_command(df: Dockerfile, command: list[str]) -> list[str]:
    """The image's argv run here: ``python`` is this interpreter, image paths map to the repo."""
    out = [map_image_path(df, a) for a in command]
    if out and out[0] in ("python", "python3"):
        out[0] = sys.executable
    return out


def image_environment(df: Dockerfile, overrides: Mapping[str, str] | None = None) -> dict[str, str]:
    """This machine's environment without any PANEL_/BOKEH_ settings, plus the image's ENV."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PANEL_", "BOKEH_"))}
    for name, value in df.env.items():
        if name == "PATH":
            continue  # the image's /opt/venv/bin is this checkout's interpreter here
        if name == "NUMBA_CACHE_DIR":
            continue  # the image's directory; here numba's own (this checkout's)
        env[name] = value
    env.setdefault("MPLCONFIGDIR", tempfile.gettempdir())
    env.update(overrides or {})
    return env


# ----------------------------------------------------------------------------- server


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LabServer:
    """The image's command on a loopback port, as a context manager."""

    def __init__(
        self,
        env: Mapping[str, str] | None = None,
        extra_args: Iterable[str] = (),
        probe: bool = False,
        startup_timeout: float = 120.0,
        log_path: Path | None = None,
    ) -> None:
        self.dockerfile = read_dockerfile()
        self.port = free_port()
        overrides = {
            # one server process unless env asks for more (the image defaults to auto): the
            # probes and measurements here are of one process (MUSCLE_LAB_NUM_PROCS runs
            # them against another count, e.g. the security probes against auto)
            "PANEL_NUM_PROCS": os.environ.get("MUSCLE_LAB_NUM_PROCS", "1"),
            "PANEL_PORT": str(self.port),
            "PANEL_ADDRESS": "127.0.0.1",
            "PANEL_ALLOW_WEBSOCKET_ORIGIN": f"localhost:{self.port},127.0.0.1:{self.port}",
        }
        overrides.update(env or {})
        self.env = image_environment(self.dockerfile, overrides)
        self.prefix = "/" + self.env.get("PANEL_PREFIX", "").strip("/")
        self.prefix = "" if self.prefix == "/" else self.prefix
        args = list(extra_args)
        self._tmp = tempfile.TemporaryDirectory(prefix="muscle-load-")
        self.probe_file: Path | None = None
        if probe:
            self.probe_file = Path(self._tmp.name) / "probe.jsonl"
            self.env["MUSCLE_LOAD_PROBE_FILE"] = str(self.probe_file)
            args += ["--setup", str(PROBE), "--stats-log-frequency", "1000"]
        self.argv = image_command(self.dockerfile, self.dockerfile.entrypoint + self.dockerfile.cmd)
        self.argv += args
        self.log_path = log_path or Path(self._tmp.name) / "server.log"
        self.startup_timeout = startup_timeout
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}{self.prefix}"

    @property
    def origin(self) -> str:
        return f"http://localhost:{self.port}"

    def __enter__(self) -> LabServer:
        self._log = open(self.log_path, "wb")  # closed in __exit__
        self.proc = subprocess.Popen(
            self.argv, env=self.env, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO
        )
        deadline = time.monotonic() + self.startup_timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            if self.liveness() == 200:
                return self
            time.sleep(0.25)
        self.__exit__(None, None, None)
        raise RuntimeError(f"server not live after {self.startup_timeout} s:\n{self.log()}")

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None and self.proc.poll() is None:
            # --num-procs workers are children of the server; Bokeh's parent does not
            # stop them on SIGTERM (Docker would SIGKILL them when PID 1 exits), so
            # they are stopped here by their own ids.
            try:
                workers = psutil.Process(self.proc.pid).children(recursive=True)
            except psutil.NoSuchProcess:
                workers = []
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
            for w in workers:
                with contextlib.suppress(psutil.NoSuchProcess):
                    w.terminate()
            _, alive = psutil.wait_procs(workers, timeout=5)
            for w in alive:
                with contextlib.suppress(psutil.NoSuchProcess):
                    w.kill()
        if not self._log.closed:
            self._log.close()

    def cleanup(self) -> None:
        self._tmp.cleanup()

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def liveness(self, query: str = "", timeout: float = 5.0) -> int | None:
        import urllib.error
        import urllib.request

        try:
            with urllib.request.urlopen(f"{self.base_url}/liveness{query}", timeout=timeout) as r:
                return r.status
        except urllib.error.HTTPError as err:
            return err.code
        except OSError:
            return None

    def rss_bytes(self) -> int:
        """Resident memory of the server and its worker processes."""
        assert self.proc is not None
        p = psutil.Process(self.proc.pid)
        procs = [p, *p.children(recursive=True)]
        total = 0
        for q in procs:
            with contextlib.suppress(psutil.NoSuchProcess):
                total += q.memory_info().rss
        return total

    def cpu_seconds(self) -> float:
        assert self.proc is not None
        p = psutil.Process(self.proc.pid)
        t = p.cpu_times()
        return t.user + t.system

    def session_counts(self) -> dict[str, Any] | None:
        """Bokeh's own count of sessions of /app (latest probe line per process), summed."""
        if self.probe_file is None or not self.probe_file.exists():
            return None
        latest: dict[int, dict[str, Any]] = {}
        for line in self.probe_file.read_text(encoding="utf-8").splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                rec = json.loads(line)
                if rec.get("app") == "/app":
                    latest[rec["pid"]] = rec
        if not latest:
            return None
        return {
            "sessions": sum(r["sessions"] for r in latest.values()),
            "unused": sum(r["unused"] for r in latest.values()),
            "time": min(r["time"] for r in latest.values()),
            "processes": len(latest),
        }

    def wait_sessions(self, at_most: int, timeout: float) -> dict[str, Any] | None:
        """Wait until the server reports at most ``at_most`` sessions (fresh reports only)."""
        start = time.time()
        deadline = time.monotonic() + timeout
        counts = None
        while time.monotonic() < deadline:
            counts = self.session_counts()
            if counts and counts["time"] > start and counts["sessions"] <= at_most:
                return counts
            time.sleep(0.5)
        return counts


# ------------------------------------------------------------------------ Bokeh client

_TOKEN = re.compile(r'"token":"([^"]+)"')
# Server patches that only restyle (busy spinner, stylesheets, tags) are not an answer.
_COSMETIC_ATTRS = {"css_classes", "stylesheets", "tags", "styles", "loading", "visible"}
# Models whose change *is* the answer, found by CSS class: the dashboard rewrites its
# status panel (css class "status-panel") when a result is shown, and its "messages"
# alert when a setting cannot be computed. Documents without them are answered by
# the generic rule (last content patch of the burst); see BokehSession.set_and_wait.
ANSWER_CSS = ("status-panel", "messages")
# Busy indicators have css class "loader": the dashboard's own, per session, shown while
# that session computes (its text set, emptied when idle; ``visible`` before 021aff4);
# and, in documents that have one, Panel's template indicator, which spins (css class
# "spin") whenever panel.state.busy is set, i.e. while any session of the server is busy.
BUSY_CSS = ("loader",)


class ProtocolFailure(RuntimeError):
    pass


def _walk_models(obj: Any, out: dict[str, dict[str, Any]]) -> None:
    if isinstance(obj, dict):
        if obj.get("type") == "object" and "id" in obj and "name" in obj:
            out.setdefault(
                obj["id"], {"name": obj["name"], "attributes": obj.get("attributes", {})}
            )
        for v in obj.values():
            _walk_models(v, out)
    elif isinstance(obj, list):
        for v in obj:
            _walk_models(v, out)


#: the attribute a Bokeh slider sets when the hand lets go (BokehJS: ``value_throttled``)
RELEASE = ("value_throttled",)


@dataclass
class Slider:
    id: str
    title: str
    start: float
    end: float
    step: float
    value: float


@dataclass
class Answer:
    latency: float | None  # seconds from sending the change to the last content patch
    acknowledged: bool  # the server sent OK for the PATCH-DOC
    content_events: int
    first_event: float | None  # seconds to the first server patch of any kind
    idle: float | None = None  # seconds to the busy indicator's return to idle, if seen

    @property
    def answered(self) -> bool:
        """Content arrived, or the server finished (busy -> idle) with nothing to change."""
        return self.latency is not None or self.idle is not None

    @property
    def kind(self) -> str:
        if self.latency is not None:
            return "content"
        return "idle" if self.idle is not None else "none"


class BokehSession:
    """One dashboard user without a browser: the Bokeh protocol over a websocket."""

    def __init__(
        self,
        base_url: str,
        app_path: str = "/app",
        origin: str | None = None,
        cookies: str | None = None,
        answer_css: tuple[str, ...] = ANSWER_CSS,
        query: str = "",
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.query = query  # the page's query string, "?lambda_m=1.2" (a link)
        self.answer_css = answer_css
        self.answer_ids: set[str] = set()
        self.app_path = app_path
        self.origin = origin
        self.cookies = cookies
        self.models: dict[str, dict[str, Any]] = {}
        self.sliders: list[Slider] = []
        self._ws: Any = None
        self._reader: asyncio.Task[None] | None = None
        self._acks: dict[str, asyncio.Future[float]] = {}
        self._events: asyncio.Queue[tuple[float, list[dict[str, Any]]]] = asyncio.Queue()
        self.closed_by_server = asyncio.Event()
        self.open_seconds: float | None = None
        # the parts of open_seconds: GET of the page (the server runs the app and renders
        # the HTML), websocket connect (to the server's ACK), PULL-DOC (the server
        # serialises the document)
        self.get_seconds: float | None = None
        self.connect_seconds: float | None = None
        self.pull_seconds: float | None = None
        self.busy_ids: set[str] = set()
        self.patches_before_pull = 0  # PATCH-DOC messages that came before the pulled page
        self.trace: list[tuple[float, list[dict[str, Any]]]] | None = None  # set [] to record

    # -- framing
    @staticmethod
    def _frames(msgtype: str, content: dict[str, Any]) -> tuple[str, list[str]]:
        msgid = uuid.uuid4().hex
        header = {"msgid": msgid, "msgtype": msgtype}
        return msgid, [json.dumps(header), "{}", json.dumps(content)]

    async def _send(self, msgtype: str, content: dict[str, Any]) -> str:
        msgid, frames = self._frames(msgtype, content)
        for frame in frames:
            await self._ws.write_message(frame)
        return msgid

    async def open(self, timeout: float = 60.0, ready: bool = True) -> None:
        """Open the page as BokehJS does. ``ready=False`` stops after the document is
        pulled, before ``document_ready`` (a browser still building its views; then
        :meth:`send_ready`)."""
        from bokeh.protocol import Protocol
        from bokeh.protocol.receiver import Receiver
        from tornado.httpclient import AsyncHTTPClient, HTTPRequest
        from tornado.websocket import websocket_connect

        t0 = time.perf_counter()
        headers = {"Cookie": self.cookies} if self.cookies else {}
        # Tornado's client queues requests beyond max_clients (default 10) and gives up
        # on queued ones after connect_timeout: let every session's GET go out at once.
        page = await AsyncHTTPClient(max_clients=1000).fetch(
            HTTPRequest(
                self.base_url + self.app_path + self.query,
                headers=headers,
                follow_redirects=False,
                connect_timeout=timeout,
                request_timeout=timeout,
            ),
            raise_error=False,
        )
        if page.code != 200:
            raise ProtocolFailure(f"GET {self.app_path} answered {page.code}")
        t_get = time.perf_counter()
        self.get_seconds = t_get - t0
        match = _TOKEN.search(page.body.decode("utf-8", "replace"))
        if not match:
            raise ProtocolFailure("no session token in the page")
        ws_url = "ws" + self.base_url[len("http") :] + self.app_path + "/ws"
        ws_headers = dict(headers)
        if self.origin:
            ws_headers["Origin"] = self.origin
        self._ws = await websocket_connect(
            HTTPRequest(ws_url, headers=ws_headers, request_timeout=timeout),
            subprotocols=["bokeh", match[1]],
        )
        self._receiver = Receiver(Protocol())
        ack = await asyncio.wait_for(self._read_message(), timeout)
        if ack is None or ack.header["msgtype"] != "ACK":
            raise ProtocolFailure(f"expected ACK, got {ack and ack.header['msgtype']}")
        t_ack = time.perf_counter()
        self.connect_seconds = t_ack - t_get
        await self._send("PULL-DOC-REQ", {})

        async def pull_reply() -> Any:
            # Patches the server sends before its reply are already in the pulled document
            # (BokehJS drops them too): counted, not applied.
            while True:
                msg = await self._read_message()
                if msg is None or msg.header["msgtype"] != "PATCH-DOC":
                    return msg
                self.patches_before_pull += 1

        reply = await asyncio.wait_for(pull_reply(), timeout)
        if reply is None or reply.header["msgtype"] != "PULL-DOC-REPLY":
            raise ProtocolFailure(f"expected PULL-DOC-REPLY, got {reply and reply.header}")
        self.pull_seconds = time.perf_counter() - t_ack
        _walk_models(reply.content["doc"], self.models)
        if not reply.content["doc"].get("roots"):
            raise ProtocolFailure(
                "the server sent an empty document: the app raised while building it "
                "(see the server log)"
            )
        for mid, m in self.models.items():
            a = m["attributes"]
            # the player's frame slider moves the animation, not the model: not a setting
            is_player = "player-frame" in (a.get("css_classes") or [])
            if (
                m["name"] == "Slider"
                and not a.get("disabled")
                and a.get("visible", True)
                and not is_player
            ):
                step = a.get("step", 1)  # Bokeh leaves defaults out (Slider.step = 1)
                self.sliders.append(
                    Slider(mid, a.get("title") or mid, a["start"], a["end"], step, a["value"])
                )
            classes = set(a.get("css_classes") or [])
            if classes & set(self.answer_css):
                self.answer_ids.add(mid)
            if classes & set(BUSY_CSS):
                self.busy_ids.add(mid)
        self._reader = asyncio.create_task(self._read_loop())
        if ready:
            await self.send_ready()
        self.open_seconds = time.perf_counter() - t0

    async def send_ready(self) -> None:
        """Announce ``document_ready``: BokehJS does once it has built the page's views."""
        ready = {"type": "event", "name": "document_ready", "values": {}}
        await self._send(
            "PATCH-DOC",
            {"events": [{"kind": "MessageSent", "msg_type": "bokeh_event", "msg_data": ready}]},
        )

    async def _read_message(self) -> Any:
        while True:
            fragment = await self._ws.read_message()
            if fragment is None:
                return None
            message = await self._receiver.consume(fragment)
            if message is not None:
                return message

    async def _read_loop(self) -> None:
        try:
            while True:
                message = await self._read_message()
                now = time.perf_counter()
                if message is None:
                    break
                kind = message.header["msgtype"]
                if kind == "OK" or kind == "ERROR":
                    fut = self._acks.pop(message.header.get("reqid"), None)
                    if fut is not None and not fut.done():
                        if kind == "OK":
                            fut.set_result(now)
                        else:
                            fut.set_exception(ProtocolFailure(str(message.content)))
                elif kind == "PATCH-DOC":
                    self._events.put_nowait((now, message.content.get("events", [])))
        finally:
            self.closed_by_server.set()
            for fut in self._acks.values():
                if not fut.done():
                    fut.set_exception(ProtocolFailure("connection closed"))

    def is_content(self, event: dict[str, Any]) -> bool:
        kind = event.get("kind")
        if kind == "ModelChanged":
            if (event.get("model") or {}).get("id") in self.busy_ids:
                return False  # a busy indicator shown or hidden, whatever the attribute
            return event.get("attr") not in _COSMETIC_ATTRS
        return kind in ("ColumnDataChanged", "ColumnsStreamed", "ColumnsPatched", "RootAdded")

    def drain(self) -> None:
        while not self._events.empty():
            self._events.get_nowait()

    async def change(
        self, model_id: str, attr: str, value: Any, also: tuple[str, ...] = ()
    ) -> tuple[float, str]:
        """Send one PATCH-DOC setting ``attr`` (and each of ``also``) to ``value``."""
        fut: asyncio.Future[float] = asyncio.get_running_loop().create_future()
        events = [
            {"kind": "ModelChanged", "model": {"id": model_id}, "attr": a, "new": value}
            for a in (attr, *also)
        ]
        msgid, frames = self._frames("PATCH-DOC", {"events": events})
        self._acks[msgid] = fut
        sent = time.perf_counter()
        for frame in frames:
            await self._ws.write_message(frame)
        return sent, msgid

    async def set_and_wait(
        self,
        model_id: str,
        attr: str,
        value: Any,
        settle: float = 0.25,
        timeout: float = 30.0,
        also: tuple[str, ...] = (),
    ) -> Answer:
        """Change one attribute and wait for the answer.

        If the document has answer models (``answer_css``), the answer is the first
        server patch that changes one of them (the status panel showing the new
        result): latency = send -> that patch. Otherwise the answer is the last
        non-cosmetic server patch (text, plot data, ...) of the burst that follows the
        change: collection stops once the server has been quiet
        for ``settle`` seconds after a content patch, or at ``timeout``. A change whose
        result looks the same sends no content; then the answer is the busy indicator
        going back to idle after the server acknowledged the change (see
        ``busy_state``; the dashboard's is per session, Panel's template indicator
        follows the server-wide ``panel.state.busy``).
        """
        self.drain()
        if self.trace is not None:
            self.trace.clear()
        sent, msgid = await self.change(model_id, attr, value, also)
        fut = self._acks[msgid]
        deadline = sent + timeout
        by_model = bool(self.answer_ids)
        last_content = None  # generic rule: last content patch of the burst
        answer_at = None  # answer-model rule: the patch that changed the answer model
        first_event = None
        idle = None
        n_content = 0
        while answer_at is None:
            now = time.perf_counter()
            if now >= deadline:
                break
            settling = last_content is not None and not by_model
            wait = min(settle, deadline - now) if settling else deadline - now
            try:
                t, events = await asyncio.wait_for(self._events.get(), wait)
            except TimeoutError:
                if settling:
                    answer_at = last_content
                continue
            if self.trace is not None:
                self.trace.append((t - sent, events))
            if first_event is None:
                first_event = t - sent
            content = [e for e in events if self.is_content(e)]
            if content:
                n_content += len(content)
                last_content = t
            ids = {(e.get("model") or {}).get("id") for e in content}
            if by_model and ids & self.answer_ids:
                answer_at = t
            for e in events:
                # Idle after the server acknowledged the change: it has processed it.
                # (No spin need be seen: the indicator may still spin from the last one.)
                if self.busy_state(e) is False and fut.done():
                    idle = t - sent
            if idle is not None and last_content is None and not by_model:
                break  # processed, nothing visible changed
        if answer_at is None and not by_model and last_content is not None:
            answer_at = last_content  # timed out while settling
        acknowledged = fut.done() and not fut.cancelled() and fut.exception() is None
        self._acks.pop(msgid, None)
        return Answer(
            latency=None if answer_at is None else answer_at - sent,
            acknowledged=acknowledged,
            content_events=n_content,
            first_event=first_event,
            idle=None if by_model else idle,
        )

    def busy_state(self, event: dict[str, Any]) -> bool | None:
        """True/False when the event shows a busy indicator working/idle, else None.

        The dashboard's indicator is shown and hidden by its ``text`` (``visible``
        before); Panel's template indicator spins and stops (``css_classes``). Both have
        css class ``loader``.
        """
        if event.get("kind") != "ModelChanged":
            return None
        if event.get("attr") in ("text", "visible") and (
            (event.get("model") or {}).get("id") in self.busy_ids
        ):
            return bool(event.get("new"))
        if event.get("attr") != "css_classes":
            return None
        classes = event.get("new") or []
        if "loader" not in classes:
            return None
        return "spin" in classes

    async def wait_busy(self, timeout: float = 10.0) -> tuple[bool, bool]:
        """Wait for the first server patch after a change (the busy spinner, typically).

        Returns (a patch came, it already held the answer): (True, False) means the
        server is working on the change and has not answered yet. With answer models
        (``answer_css``) the answer is a content patch of one of them; without, any
        content patch.
        """

        def answered(events: list[dict[str, Any]]) -> bool:
            content = [e for e in events if self.is_content(e)]
            if not self.answer_ids:
                return bool(content)
            return bool({(e.get("model") or {}).get("id") for e in content} & self.answer_ids)

        deadline = time.perf_counter() + timeout
        while (left := deadline - time.perf_counter()) > 0:
            try:
                _, events = await asyncio.wait_for(self._events.get(), left)
            except TimeoutError:
                return False, False
            if events:
                return True, answered(events)
        return False, False

    def abort(self) -> None:
        """Drop the TCP connection without a websocket close handshake (a killed tab)."""
        stream = getattr(self._ws, "stream", None) or getattr(
            getattr(self._ws, "protocol", None), "stream", None
        )
        if stream is not None and stream.socket is not None:
            # SO_LINGER on, 0 s: close() sends a TCP reset, as a killed browser tab may.
            linger = (1).to_bytes(4, sys.byteorder) + (0).to_bytes(4, sys.byteorder)
            stream.socket.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, linger)
            stream.close()
        else:
            self._ws.close()
        if self._reader is not None:
            self._reader.cancel()

    async def close(self) -> None:
        if self._ws is not None:
            self._ws.close()
        if self._reader is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(self._reader, 5)


def slider_value(slider: Slider, rng: Any) -> float:
    """A random on-grid slider value different from the current one."""
    n = max(1, round((slider.end - slider.start) / slider.step))
    for _ in range(10):
        v = slider.start + slider.step * int(rng.integers(0, n + 1))
        v = round(min(max(v, slider.start), slider.end), 12)
        if v != slider.value:
            return v
    return slider.start if slider.value != slider.start else slider.end


def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    import numpy as np

    return float(np.percentile(np.asarray(values), q))
