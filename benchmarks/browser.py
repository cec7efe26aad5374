"""The dashboard in a real browser, end to end (issue 8, items 5 and 6).

Debian's Chromium, headless with software rendering (SwiftShader WebGL, the flags of
tests/ui), driven by Playwright at 1920 x 1080, against the lab image's ``panel serve``
command on a loopback port (``--server plain``: plain ``panel serve app``). Each *target*
is an app: ``main=ref:main`` (the app and the solver of a git ref, exported to a
temporary directory and run with that ref's ``src`` first on PYTHONPATH), ``NAME=path:DIR``
(a checkout) or ``this=worktree`` (this checkout). Targets run one after another on the
same machine, so compare them within one run of this script.

What "drawn" means. The page carries benchmarks/browser_page.js (an init script): it
wraps BokehJS 3.9's ``PlotView._actual_paint``, the call that draws a plot's canvas, and
logs the end of every call with the page's own clock (``performance.now()``, zero at
the start of the navigation); it also logs every websocket message with its size and
every key Enter, pointer press and release on the document (capture phase). Bokeh's own
``Document.idle`` fires once per document (after the first render), so it could mark a
load but not an update; the paint log serves both. An input has been *processed* when,
after it:

* the server has answered (at least one websocket message in, and the status panel's
  text has changed, or the scenario's own condition holds, e.g. the stability map's
  marker shows the new lambda_M),
* no Panel loading overlay is on screen,
* and nothing happened for ``--quiet`` ms (no paint, no message in).

The latency is then *last plot paint - input*, the input being the moment the user acts
(Enter pressed, button clicked, slider released), read from this process's wall clock
and put on the page's clock; a busy page sees the event itself later (``event_delay_ms``).
The quiet time is not counted. A drag moves the mouse with the wall clock, up to 60 moves
a second, each to where the hand is by then (as a browser coalesces a real mouse's moves
while it is busy).

Scenarios (``--only``):

load      navigation start -> every displayed plot drawn and quiet; fresh browser
          context each time (no cache), ``--loads`` times.
inputs    at N = 17: lambda_M typed and dragged, chi_BM typed and dragged, kappa/sigma0
          typed, N typed, the five paper-case buttons; a split run at N = 1000 (N
          typed, then "Perturb again"); websocket bytes in and out per update and the
          server's CPU seconds (psutil) per update.
sweep     at N = 17, lambda_M dragged from 0.8 to 1.5 in 2 s: release -> processed, and
          whether the plots follow the hand: the map marker's lambda_M is sampled every
          20 ms; *lag* is, for each new value shown during the drag, the time since the
          hand (moving evenly from 0.8 to 1.5) passed that value; *max gap* the longest
          time with no new value on screen. We read "the plots follow the handle" as a
          max gap <= 500 ms and a median lag <= 300 ms.
animation play at N = 17 and N = 1000 for ``--play`` s at the default "1x (real time)":
          paints per second of each plot, frames per second of the time readout, and
          muscle seconds shown per wall second (1.0 is real time).
crowd     ``--crowd`` pages (default 8) opened at once, each in its own context: each
          page's load time, and every request that went anywhere but the server
          (those are blocked and counted; there is no internet here anyway).

    .venv/bin/python benchmarks/browser.py                       # main and this checkout
    .venv/bin/python benchmarks/browser.py --target main=ref:main --only load inputs
    .venv/bin/python benchmarks/browser.py --target new=path:/some/checkout

Writes benchmarks/results/browser.json and prints a table per target.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import itertools
import json
import os
import secrets
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import _common

sys.path.insert(0, str(_common.HERE / "load"))
from harness import free_port, image_environment, read_dockerfile

INIT_SCRIPT = (_common.HERE / "browser_page.js").read_text(encoding="utf-8")
CHROMIUM, CHROMIUM_ARGS = _common.CHROMIUM, _common.CHROMIUM_ARGS
VIEWPORT = {"width": 1920, "height": 1080}
SCENARIOS = ("load", "inputs", "sweep", "animation", "crowd")
PRESETS = (  # label prefix -> (lambda_M, chi_BM) it sets (app/muscle_dashboard/controls.py)
    ("Fig. 3: λ_M = 0.85", 0.85, 0.0),
    ("Fig. 3: λ_M = 1.15", 1.15, 0.0),
    ("Fig. 3: λ_M = 1.45", 1.45, 0.0),
    ("Fig. 6: stabilised", 1.15, 0.0015),
    ("Fig. 7: χ_BM sweep", 1.15, 0.0),
)


# --------------------------------------------------------------------------- targets


@dataclass
class Target:
    """An app to serve: its checkout root, and a ``src`` to put first on PYTHONPATH."""

    name: str
    root: Path
    src: Path | None
    label: str
    tmp: tempfile.TemporaryDirectory[str] | None = None

    @classmethod
    def parse(cls, spec: str) -> Target:
        name, _, where = spec.partition("=")
        if not name or not where:
            raise SystemExit(
                f"--target must be NAME=ref:REF, NAME=path:DIR or NAME=worktree: {spec}"
            )
        if where == "worktree":
            return cls(name, _common.ROOT, None, f"worktree {_git('rev-parse', '--short', 'HEAD')}")
        kind, _, value = where.partition(":")
        if kind == "path":
            root = Path(value).resolve()
            return cls(name, root, root / "src", f"path {root}")
        if kind != "ref":
            raise SystemExit(f"unknown target kind {kind!r} in {spec}")
        commit = _git("rev-parse", "--verify", value + "^{commit}")
        if not commit:
            raise SystemExit(f"not a git ref: {value}")
        tmp = tempfile.TemporaryDirectory(prefix=f"browser-bench-{name}-")
        archive = subprocess.run(
            ["git", "archive", "--format=tar", commit, "app", "src", "deploy"],
            cwd=_common.ROOT,
            capture_output=True,
            check=True,
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp.name], input=archive, check=True)
        root = Path(tmp.name)
        return cls(name, root, root / "src", f"{value} ({commit[:10]})", tmp)

    def cleanup(self) -> None:
        if self.tmp is not None:
            self.tmp.cleanup()


def _git(*args: str) -> str:
    out = subprocess.run(["git", *args], cwd=_common.ROOT, capture_output=True, text=True)
    return out.stdout.strip()


class Server:
    """``panel serve`` of the target's app on a free port.

    ``mode="lab"``: the lab image's command (deploy/entrypoint.py with the Dockerfile's
    ENV: --num-threads 4, 10-s unused-session lifetime, ...). ``mode="plain"``: plain
    ``panel serve app`` as ``make serve`` and tests/ui run it.
    """

    def __init__(self, target: Target, log_dir: Path, mode: str = "lab") -> None:
        self.port = free_port()
        env = image_environment(
            read_dockerfile(),
            {
                "PANEL_PORT": str(self.port),
                "PANEL_ADDRESS": "127.0.0.1",
                "PANEL_ALLOW_WEBSOCKET_ORIGIN": f"127.0.0.1:{self.port}",
                "PANEL_NUM_PROCS": "1",  # one server, as the plain mode's
                **EXTRA_ENV,
            },
        )
        if mode == "lab":
            # the target's own lab server (its deploy/), so that a ref is served as it was
            entry = target.root / "deploy" / "entrypoint.py"
            if not entry.exists():
                entry = _common.ROOT / "deploy" / "entrypoint.py"
            printed = subprocess.run(
                [sys.executable, str(entry), "--print-command"],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            argv = json.loads(printed.stdout)["argv"]
            argv[argv.index("serve") + 1] = str(target.root / "app")
        else:
            argv = [sys.executable, "-m", "panel", "serve", str(target.root / "app"),
                    "--port", str(self.port), "--address", "127.0.0.1",
                    "--allow-websocket-origin", f"127.0.0.1:{self.port}"]  # fmt: skip
        # the entry point turns the PANEL_ settings into flags and drops them (both refused)
        env = {k: v for k, v in env.items() if not k.startswith("PANEL_")}
        self.argv = argv
        if mode == "lab":
            env["BOKEH_SECRET_KEY"] = secrets.token_urlsafe(32)  # for --session-ids signed
        if target.src is not None:
            env["PYTHONPATH"] = os.pathsep.join([str(target.src), env.get("PYTHONPATH", "")])
        self.env = env
        self.cwd = target.root
        self.log_path = log_dir / f"server-{target.name}.log"
        self.proc: subprocess.Popen[bytes] | None = None
        #: the uncaught errors of every page opened against this server
        self.page_errors: list[str] = []

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/app"

    def __enter__(self) -> Server:
        import urllib.request

        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            self.argv,
            env=self.env,
            cwd=self.cwd,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited; see {self.log_path}")
            with contextlib.suppress(OSError):
                static = f"http://127.0.0.1:{self.port}/static/js/bokeh.min.js"
                with urllib.request.urlopen(static, timeout=5):
                    return self
            time.sleep(0.5)
        self.__exit__()
        raise RuntimeError(f"server not live after 180 s; see {self.log_path}")

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)  # its own session: only our processes
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        self._log.close()

    def cpu_seconds(self) -> float:
        import psutil

        assert self.proc is not None
        try:
            t = psutil.Process(self.proc.pid).cpu_times()
        except psutil.Error:
            return float("nan")
        return t.user + t.system


# ------------------------------------------------------------------------------ pages


#: --backend: the Bokeh output backend forced on every plot after a page has loaded
#: (None: as the app draws them)
BACKEND: str | None = None
#: more environment for the server (benchmarks/browser_profile.py --unminified)
EXTRA_ENV: dict[str, str] = {}


class Page:
    """One browser context and page with the instrumentation, external requests blocked."""

    def __init__(self, browser: Any, server: Server) -> None:
        self.browser = browser
        self.server = server
        self.backend = BACKEND
        self.blocked: list[str] = []
        self.failed: list[str] = []
        self.release_sent: float | None = None  # page clock, set by drag_to

    async def open(self, query: str = "") -> float:
        """Navigate; returns the wall time (perf_counter) at which navigation started."""
        self.context = await self.browser.new_context(viewport=VIEWPORT)
        if self.backend:
            await self.context.add_init_script(f"window.__bxBackend = {json.dumps(self.backend)};")
        await self.context.add_init_script(INIT_SCRIPT)
        origin = f"http://127.0.0.1:{self.server.port}"

        async def only_the_server(route: Any) -> None:
            url = route.request.url
            if url.startswith((origin, "ws://127.0.0.1", "data:", "blob:")):
                await route.continue_()
            else:
                self.blocked.append(url)
                await route.abort()

        await self.context.route("**/*", only_the_server)
        self.page = await self.context.new_page()
        self.page.set_default_timeout(600_000)
        self.page.on("requestfailed", lambda r: self.failed.append(r.url))
        self.page.on("pageerror", lambda e: self.server.page_errors.append(str(e)[:200]))
        started = time.perf_counter()
        await self.page.goto(self.server.url + query, wait_until="commit")
        return started

    async def close(self) -> None:
        await self.context.close()

    async def js(self, expr: str, arg: Any = None) -> Any:
        return await self.page.evaluate(expr, arg)

    async def settled(
        self,
        t0: float,
        *,
        quiet_ms: float,
        status_before: str | None = None,
        condition: str | None = None,
        timeout: float = 600.0,
        load: bool = False,
    ) -> dict[str, Any]:
        """Wait until everything the input at page time t0 caused is drawn (module doc).

        A page that has drawn no plot 120 s after its navigation is broken (see the
        server's log): that raises at once.
        """
        deadline = time.monotonic() + timeout
        started = time.monotonic()
        while True:
            st = await self.js("(t0) => __bx.since(t0)", t0)
            if st["quiet"] >= quiet_ms and (load or st["n_in"] > 0):
                check = await self.js(
                    """([load, cond]) => ({
                      busy: __bx.busy(),
                      status: __bx.statusText(),
                      verdict: __bx.verdict(),
                      plots: __bx.plotViews().length,
                      backends: __bx.backends(),
                      unpainted: __bx.plotViews().filter((v) => !__bx.paints.some(
                          ([, id]) => id === v.model.id)).length,
                      cond: cond ? eval(cond) : null,
                    })""",
                    [load, condition],
                )
                changed = status_before is None or check["status"] != status_before
                # a condition that holds settles it; one the page cannot tell (null) leaves
                # it to the status panel's change
                answered = check["cond"] is True or (check["cond"] is None and changed)
                if load:
                    answered = (
                        check["verdict"] not in (None, "computing")
                        and check["plots"] > 0
                        and check["unpainted"] == 0
                        and check["cond"] is not False
                    )
                if answered and check["busy"] == 0:
                    st2 = await self.js("(t0) => __bx.since(t0)", t0)
                    if st2["n_paints"] == st["n_paints"] and st2["n_in"] == st["n_in"]:
                        return {**st, **check}
            broken = load and st["n_paints"] == 0 and time.monotonic() - started > 120
            if broken or time.monotonic() > deadline:
                sizes = await self.js(
                    """() => __bx.plotViews().map((v) => [v.model.id,
                         Math.round(v.bbox.width), Math.round(v.bbox.height)])"""
                )
                raise TimeoutError(f"not settled after {timeout} s: {st}; plots {sizes}")
            await asyncio.sleep(0.1)

    async def status(self) -> str | None:
        return await self.js("() => __bx.statusText()")

    async def box(self, control: str) -> Any:
        return self.page.locator(f".ctl-{control} input.bk-input").first

    async def type_value(self, control: str, value: Any) -> float:
        """Type ``value`` into the control's box and press Enter; returns when (page clock)."""
        box = await self.box(control)
        await box.fill(str(value))
        pressed = await self.page_clock()
        await box.press("Enter")
        return pressed

    async def click(self, locator: Any) -> float:
        """Click; returns when (page clock) the click was sent."""
        await locator.scroll_into_view_if_needed()
        clicked = await self.page_clock()
        await locator.click()
        return clicked

    async def drag_to(self, control: str, value: float, seconds: float) -> float:
        """Press the slider's handle, move it to ``value`` in ``seconds``, release.

        The hand follows the wall clock: up to 60 moves a second, each to where the hand
        is by then (a busy page takes each move late; the next one then jumps ahead, as
        the browser coalesces a real mouse's moves). Returns the page-clock time of the
        release as the hand made it: ``seconds`` after the press. ``release_sent``: when
        the release was sent (page clock): after the last move, which Playwright sends
        only once the page has taken the one before (at its next frame).
        """
        knob = self.page.locator(handle(control)).first
        await knob.scroll_into_view_if_needed()
        track = f".slider-{control} .noUi-base, .ctl-{control} .noUi-base"
        base = await self.page.locator(track).first.bounding_box()
        hb = await knob.bounding_box()
        rng = await self.js("(s) => __bx.sliderRange(s)", handle(control))
        if rng is None:
            raise RuntimeError(f"no slider model found for {control}")
        lo, hi = rng
        x0, y = hb["x"] + hb["width"] / 2, hb["y"] + hb["height"] / 2
        x1 = base["x"] + (value - lo) / (hi - lo) * base["width"]
        mouse = self.page.mouse
        await mouse.move(x0, y)
        origin = await self.js("() => performance.timeOrigin")
        pressed = await self.page_clock()
        await mouse.down()
        start = time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            await mouse.move(x0 + (x1 - x0) * elapsed / seconds, y)
            await asyncio.sleep(max(0.0, 1 / 60 - (time.perf_counter() - start - elapsed)))
        await mouse.move(x1, y)
        # on the page's clock, without a round trip that would delay the release itself
        self.release_sent = time.time() * 1e3 - origin
        await mouse.up()
        return pressed + seconds * 1e3

    async def page_clock(self) -> float:
        """Now on the page's clock (performance.now()), from this process's wall clock."""
        origin = await self.js("() => performance.timeOrigin")
        return time.time() * 1e3 - origin

    async def slider_value(self, control: str) -> float:
        return await self.js("(s) => __bx.sliderValue(s)", handle(control))

    async def play(self, on: bool = True) -> None:
        """Start (stop) the chain's player: Panel's Player before, a play/pause button now."""
        panel_player = self.page.locator(".bk-panel-models-widgets-Player")
        if await panel_player.count():
            await panel_player.locator("button.play" if on else "button.pause").first.click()
        else:
            await self.page.locator(".player-play").first.click()  # toggles

    async def park_mouse(self) -> None:
        """Away from every plot (a hover would repaint it)."""
        await self.page.mouse.move(2, 2)


async def measure(
    page: Page, act: Any, *, kind: str, quiet_ms: float, condition: str | None = None
) -> dict[str, Any]:
    """Run ``act`` (an input), wait until processed.

    ``act`` returns the page-clock time of the user's action (Enter, click or release
    sent); latencies count from there. ``event_delay_ms`` is how much later the page's
    document saw that event (``kind``): a busy page sees its input late.
    """
    await page.park_mouse()
    before = await page.status()
    mark = await page.js("() => performance.now()")
    cpu0 = page.server.cpu_seconds()
    page.release_sent = None
    t_user = await act()
    st = await page.settled(t_user, quiet_ms=quiet_ms, status_before=before, condition=condition)
    t_event = await page.js(f"() => __bx.lastInput({json.dumps(kind)})")
    if t_event is None or t_event < mark:
        raise RuntimeError(f"no {kind} event reached the page")
    cpu1 = page.server.cpu_seconds()
    timeline = await page.js("(t0) => __bx.timeline(t0)", t_user)
    return {
        "t_user": t_user,
        "latency_ms": None if st["last_paint"] is None else st["last_paint"] - t_user,
        "event_delay_ms": t_event - t_user,
        # a drag's release, sent this late by the harness (the page saw it event_delay_ms late)
        "release_sent_ms": None if page.release_sent is None else page.release_sent - t_user,
        "first_bytes_ms": None if st["first_in"] is None else st["first_in"] - t_user,
        "last_message_ms": None if st["last_in"] is None else st["last_in"] - t_user,
        "paints": st["n_paints"],
        "plots_painted": st["plots_painted"],
        "bytes_in": st["bytes_in"],
        "bytes_out": st["bytes_out"],
        "messages_in": st["n_in"],
        "server_cpu_s": cpu1 - cpu0,
        "verdict": st["verdict"],
        "timeline": [[round(t, 1), what, x] for t, what, x in timeline],
    }


def handle(control: str) -> str:
    """The slider handle of a control (this app: .slider-NAME; before: .ctl-NAME)."""
    return f".slider-{control} .noUi-handle, .ctl-{control} .noUi-handle"


def _near(name: str, value: float | None = None) -> str:
    """JS: the plots show ``value`` of lambda_m or chi_bm (None: the slider's value);
    null when the page shows no such value (then the status panel's change counts)."""
    target = repr(value) if value is not None else f"__bx.sliderValue('{handle(name)}')"
    return (
        f"((x, v) => x === null ? null : v !== null && Math.abs(x - v) < 1e-9)"
        f"(__bx.shown().{name}, {target})"
    )


# -------------------------------------------------------------------------- scenarios


async def scenario_load(browser: Any, server: Server, repeats: int, quiet: float) -> dict:
    runs = []
    for _ in range(repeats):
        page = Page(browser, server)
        cpu0 = server.cpu_seconds()
        await page.open()
        st = await page.settled(0.0, quiet_ms=quiet, load=True)
        runs.append(
            {
                "load_ms": st["last_paint"],
                "plots": st["plots"],
                "backends": st["backends"],
                "bytes_in": st["bytes_in"],
                "server_cpu_s": server.cpu_seconds() - cpu0,
                "blocked": list(page.blocked),
            }
        )
        await page.close()
    return {"runs": runs}


async def scenario_inputs(browser: Any, server: Server, quiet: float) -> dict:
    page = Page(browser, server)
    await page.open()
    await page.settled(0.0, quiet_ms=quiet, load=True)
    out: dict[str, list[dict[str, Any]]] = {}

    async def run(name: str, act: Any, kind: str, condition: str | None = None) -> None:
        res = await measure(page, act, kind=kind, quiet_ms=quiet, condition=condition)
        out.setdefault(name, []).append(res)
        print(
            f"    {name}: {_ms(res['latency_ms'])}, {res['bytes_in'] / 1e3:.1f} kB in", flush=True
        )

    for v in (1.2, 1.1, 1.25, 1.05, 1.3):
        await run(
            "lambda_m typed",
            lambda v=v: page.type_value("lambda_m", v),
            "enter",
            _near("lambda_m", v),
        )
    for v in (1.22, 1.12, 1.27):
        await run(
            "lambda_m dragged",
            lambda v=v: page.drag_to("lambda_m", v, 0.3),
            "pointerup",
            _near("lambda_m"),
        )
    for v in (0.0005, 0.001, 0.0002):
        await run(
            "chi_bm typed", lambda v=v: page.type_value("chi_bm", v), "enter", _near("chi_bm", v)
        )
    for v in (0.0007, 0.0003, 0.0012):
        await run(
            "chi_bm dragged",
            lambda v=v: page.drag_to("chi_bm", v, 0.3),
            "pointerup",
            _near("chi_bm"),
        )
    for v in (4.0, 6.0, 8.0):
        await run("kappa_ratio typed", lambda v=v: page.type_value("kappa_ratio", v), "enter")
    for v in (18, 19, 21):
        await run("segments typed", lambda v=v: page.type_value("segments", v), "enter")
    for label, lam, chi in PRESETS:
        cond = f"{_near('lambda_m', lam)} && {_near('chi_bm', chi)}"
        button = page.page.get_by_text(label).first
        await run("paper-case button", lambda b=button: page.click(b), "pointerup", cond)
    # the last case is lambda_M = 1.15, chi_BM = 0: on the dip, so N = 1000 splits
    await run("split run N=1000 (N typed)", lambda: page.type_value("segments", 1000), "enter")
    again = page.page.get_by_text("Perturb again").first
    if not await again.is_visible():  # behind "More settings" in this app
        await page.page.locator(".ctl-more").first.click()
        await again.wait_for(state="visible")
        await page.settled(await page.page_clock(), quiet_ms=quiet, load=True)
    await run("split run N=1000 (Perturb again)", lambda: page.click(again), "pointerup")
    await page.close()
    return out


SWEEP = (0.8, 1.5, 2.0)  # lambda_M from, to, in seconds


async def scenario_sweep(browser: Any, server: Server, quiet: float) -> dict:
    lam0, lam1, seconds = SWEEP
    page = Page(browser, server)
    await page.open(f"?lambda_m={lam0}")
    await page.settled(0.0, quiet_ms=quiet, load=True)
    await page.js("(s) => __bx.startSampling(s)", handle("lambda_m"))
    res = await measure(
        page,
        lambda: page.drag_to("lambda_m", lam1, seconds),
        kind="pointerup",
        quiet_ms=quiet,
        condition=_near("lambda_m"),
    )
    samples = await page.js("() => __bx.stopSampling()")
    t_release = res["t_user"]
    res.update(_follow(samples, t_release - seconds * 1e3, t_release, lam0, lam1))
    res["final_slider"] = await page.slider_value("lambda_m")
    res["final_shown"] = await page.js("() => __bx.shown().lambda_m")
    await page.close()
    return res


def _follow(
    samples: list[list[float]], t_press: float, t_release: float, lam0: float, lam1: float
) -> dict[str, Any]:
    """How the plots followed the hand during the drag (see the module docstring).

    The hand is at lam0 + (lam1 - lam0) (t - t_press) / (t_release - t_press); a value
    shown at time t lags by t minus the time the hand passed it. Times: page clock, ms.
    """
    span = t_release - t_press
    changes, lags = [], []
    previous = None
    for t, _slider, shown in samples:
        if not t_press <= t <= t_release or shown is None or shown == previous:
            continue
        previous = shown
        changes.append(t)
        passed = t_press + span * (shown - lam0) / (lam1 - lam0)
        lags.append(t - passed)
    gaps = [b - a for a, b in zip([t_press, *changes], [*changes, t_release], strict=True)]
    return {
        "shown_during_drag": len(changes),
        "max_gap_ms": max(gaps),
        "lag_median_ms": statistics.median(lags) if lags else None,
        "lag_max_ms": max(lags) if lags else None,
    }


async def scenario_animation(browser: Any, server: Server, quiet: float, seconds: float) -> dict:
    out = {}
    for n in (17, 1000):
        page = Page(browser, server)
        await page.open(f"?segments={n}&lambda_m=1.15")
        try:
            await page.settled(0.0, quiet_ms=quiet, load=True, timeout=300)
        except TimeoutError as exc:  # reported; the other N is still measured
            out[f"N={n}"] = {"error": str(exc)}
            await page.close()
            continue
        await page.park_mouse()
        await page.play()
        await asyncio.sleep(1.0)  # past the first frames
        # sampled, so that a loop back to the start counts as going on (the run is 6 s)
        samples = [await page.js(READOUT)]
        while samples[-1]["now"] - samples[0]["now"] < seconds * 1e3:
            await asyncio.sleep(0.1)
            samples.append(await page.js(READOUT))
        start, end = samples[0], samples[-1]
        await page.play(False)
        paints = await page.js(
            """([a, b]) => { const n = {}; for (const [t, id] of __bx.paints)
                 if (t >= a && t <= b) n[id] = (n[id] || 0) + 1;
               const title = (id) => { const v = __bx.plots.get(id);
                 return v && v.model.title ? String(v.model.title.text) : id; };
               return Object.entries(n).map(([id, k]) => [title(id), k]); }""",
            [start["now"], end["now"]],
        )
        bytes_in = await page.js(
            """([a, b]) => __bx.ws.filter(([t, , i]) => i && t >= a && t <= b)
                 .reduce((s, [, n]) => s + n, 0)""",
            [start["now"], end["now"]],
        )
        wall = (end["now"] - start["now"]) / 1e3
        frames, muscle = _advance(samples, "frame", "frames"), _advance(samples, "t", "t_end")
        best = max(paints, key=lambda p: p[1]) if paints else (None, 0)
        out[f"N={n}"] = {
            "wall_s": wall,
            "readout_fps": None if frames is None else frames / wall,
            "plot_fps": best[1] / wall,
            "plot": best[0],
            "paints_per_s": {title: k / wall for title, k in paints},
            "muscle_s_per_wall_s": None if muscle is None else muscle / wall,
            "bytes_in_per_s": bytes_in / wall,
        }
        await page.close()
    return out


READOUT = """() => { const el = __bx.deepAll('[data-frame]')[0];
  const m = el ? /t = ([0-9.]+) s of ([0-9.]+) s/.exec(el.textContent) : null;
  const f = el ? /of ([0-9]+)$/.exec(el.textContent.trim()) : null;
  return {now: performance.now(), frame: el ? Number(el.dataset.frame) : null,
          t: m ? Number(m[1]) : null, t_end: m ? Number(m[2]) : null,
          frames: f ? Number(f[1]) - 1 : null}; }"""


def _advance(samples: list[dict[str, Any]], key: str, end: str) -> float | None:
    """How far ``key`` went over the samples, a jump back (the loop) counted as going on
    from the end (``end``: the last value) to the start."""
    values = [(s[key], s[end]) for s in samples]
    if any(v is None for pair in values for v in pair):
        return None
    total = 0.0
    for (a, last), (b, _) in itertools.pairwise(values):
        total += b - a if b >= a else (last - a) + b
    return total


async def scenario_crowd(browser: Any, server: Server, pages: int, quiet: float) -> dict:
    crowd = [Page(browser, server) for _ in range(pages)]
    t_start = time.perf_counter()

    async def one(page: Page) -> dict[str, Any]:
        started = await page.open()
        st = await page.settled(0.0, quiet_ms=quiet, load=True, timeout=900)
        done = time.perf_counter()
        return {
            "load_ms": st["last_paint"],
            "done_after_s": done - t_start,
            "started_after_s": started - t_start,
            "blocked": list(page.blocked),
            "failed": list(page.failed),
        }

    runs = await asyncio.gather(*(one(p) for p in crowd))
    for p in crowd:
        await p.close()
    return {"pages": runs}


# ---------------------------------------------------------------------------- driver


async def _scenario(name: str, browser: Any, server: Server, args: argparse.Namespace) -> Any:
    if name == "load":
        return await scenario_load(browser, server, args.loads, args.quiet)
    if name == "inputs":
        return await scenario_inputs(browser, server, args.quiet)
    if name == "sweep":
        return await scenario_sweep(browser, server, args.quiet)
    if name == "animation":
        return await scenario_animation(browser, server, args.quiet, args.play)
    return await scenario_crowd(browser, server, args.crowd, args.quiet)


async def run_target(target: Target, args: argparse.Namespace, log_dir: Path) -> dict:
    from playwright.async_api import async_playwright

    result: dict[str, Any] = {"label": target.label}
    with Server(target, log_dir, args.server) as server:
        result["server_argv"] = server.argv
        async with async_playwright() as pw:
            browser = await pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                # one untimed page: the server's first page imports and computes once
                warm = Page(browser, server)
                await warm.open()
                try:
                    await warm.settled(0.0, quiet_ms=args.quiet, load=True, timeout=180)
                except TimeoutError as exc:  # reported; the measured pages will tell
                    print(f"  [{target.name}] the first page did not settle: {exc}", flush=True)
                    result["first_page_failed"] = str(exc)
                await warm.close()
                for name in args.only:
                    print(f"  [{target.name}] {name} (load {_common.load_average()})", flush=True)
                    t = time.perf_counter()
                    try:
                        result[name] = await _scenario(name, browser, server, args)
                    except TimeoutError as exc:  # reported in the table; the others run
                        print(f"  [{target.name}] {name} failed: {exc}", flush=True)
                        result.setdefault("failed", {})[name] = str(exc)
                    result.setdefault("scenario_wall_s", {})[name] = time.perf_counter() - t
            finally:
                await browser.close()
        result["page_errors"] = server.page_errors
    return result


def _ms(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.0f} ms" if x < 1000 else f"{x / 1e3:.2f} s"


def _med(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


#: issue 8, item 5: the bar of each input (ms from the input to the last plot drawn)
BARS_MS = {
    "lambda_m typed": 150,
    "lambda_m dragged": 150,
    "chi_bm typed": 150,
    "chi_bm dragged": 150,
    "kappa_ratio typed": 300,
    "segments typed": 300,
    "paper-case button": 300,
    "split run N=1000 (N typed)": 1000,
    "split run N=1000 (Perturb again)": 1000,
}
SWEEP_BAR_MS = 1000  # fully processed within 1 s of the release
#: "the plots follow the handle": a new value on screen at least every 500 ms of the
#: drag, and half of them within 300 ms of the hand passing it (our reading of the bar)
FOLLOW_MAX_GAP_MS, FOLLOW_LAG_MS = 500, 300
FPS_BARS = {"N=17": 20.0, "N=1000": 10.0}
BYTES_BAR_N1000 = 100e3  # an update at N = 1000


def _bar(value: float | None, bar: float, unit: str, at_least: bool = False) -> str:
    if value is None:
        return f"{'>=' if at_least else '<='} {bar:g} {unit}: no value"
    met = value >= bar if at_least else value <= bar
    return f"{'>=' if at_least else '<='} {bar:g} {unit}: {'met' if met else 'NOT met'}"


def summarise(res: dict[str, Any]) -> list[list[str]]:
    """Rows: measure, median, the issue's bar and whether the median meets it, the runs."""
    rows: list[list[str]] = []
    if "load" in res:
        loads = [r["load_ms"] for r in res["load"]["runs"]]
        rows.append(["page load (navigation -> all plots drawn)", _ms(_med(loads)), "",
                     " / ".join(_ms(x) for x in loads)])  # fmt: skip
    for name, runs in res.get("inputs", {}).items():
        lat = [r["latency_ms"] for r in runs]
        kb = _med([r["bytes_in"] / 1e3 for r in runs])
        cpu = _med([r["server_cpu_s"] * 1e3 for r in runs])
        bar = _bar(_med(lat), BARS_MS[name], "ms") if name in BARS_MS else ""
        if name.startswith("split run") and kb is not None:
            bar += "; " + _bar(kb * 1e3, BYTES_BAR_N1000, "B")
        rows.append([name, _ms(_med(lat)), bar, " / ".join(_ms(x) for x in lat)
                     + f"; {kb:.1f} kB in; server CPU {cpu:.0f} ms"])  # fmt: skip
    if "sweep" in res:
        s = res["sweep"]
        rows.append(["2-s sweep of lambda_M: release -> processed", _ms(s["latency_ms"]),
                     _bar(s["latency_ms"], SWEEP_BAR_MS, "ms") + "; follows: "
                     + ("met" if s["max_gap_ms"] <= FOLLOW_MAX_GAP_MS
                        and (s["lag_median_ms"] or 1e9) <= FOLLOW_LAG_MS else "NOT met"),
                     f"{s['shown_during_drag']} values shown during the drag, lag median "
                     f"{_ms(s['lag_median_ms'])}, max gap {_ms(s['max_gap_ms'])}; "
                     f"{s['bytes_in'] / 1e3:.0f} kB in"])  # fmt: skip
    for n, a in res.get("animation", {}).items():
        if "error" in a:
            rows.append([f"animation {n}", "-", "page did not settle", a["error"][:100]])
            continue
        rows.append([f"animation {n}", f"{a['plot_fps']:.1f} fps",
                     _bar(a["plot_fps"], FPS_BARS.get(n, 0.0), "fps", at_least=True),
                     f"{a['muscle_s_per_wall_s'] or 0:.2f}x real time at 1x, readout "
                     f"{a['readout_fps'] or 0:.1f} frames/s, {a['bytes_in_per_s'] / 1e3:.0f} kB/s"
                     ])  # fmt: skip
    if "crowd" in res:
        pages = res["crowd"]["pages"]
        done = sorted(p["done_after_s"] for p in pages)
        ext = sum(bool(p["blocked"]) for p in pages)
        rows.append([f"{len(pages)} pages at once: last drawn after", f"{done[-1]:.1f} s",
                     f"every resource from the server: {'met' if ext == 0 else 'NOT met'}",
                     f"median {statistics.median(done):.1f} s; {ext} of {len(pages)} pages "
                     "asked for resources elsewhere than the server"])  # fmt: skip
    for name, error in res.get("failed", {}).items():
        rows.append([f"{name}: failed", "-", "", error[:100]])
    if "page_errors" in res:  # uncaught errors in the pages (BokehJS's, the app's)
        errors = res["page_errors"]
        rows.append(["uncaught page errors", str(len(errors)), "none: " + ("met" if not errors
                     else "NOT met"), "; ".join(sorted(set(errors)))[:100]])  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--target", action="append", help="NAME=ref:REF | NAME=path:DIR | NAME=worktree"
    )
    ap.add_argument("--only", nargs="+", choices=SCENARIOS, default=list(SCENARIOS))
    ap.add_argument("--loads", type=int, default=3, help="page loads (load scenario)")
    ap.add_argument("--crowd", type=int, default=8, help="pages opened at once")
    ap.add_argument("--play", type=float, default=5.0, help="seconds of playback measured")
    ap.add_argument("--quiet", type=float, default=1000.0, help="ms of quiet that ends an update")
    ap.add_argument("--server", choices=("lab", "plain"), default="lab", help="see Server")
    ap.add_argument(
        "--backend",
        choices=("canvas", "webgl", "svg"),
        help="draw every plot with this Bokeh backend (default: as the app does)",
    )
    ap.add_argument("--out", default="browser", help="results/<out>.json")
    args = ap.parse_args(argv)
    if not shutil.which(CHROMIUM):
        raise SystemExit(f"{CHROMIUM} is missing (make chromium)")
    global BACKEND
    BACKEND = args.backend
    targets = [Target.parse(s) for s in (args.target or ["main=ref:main", "this=worktree"])]
    results: dict[str, Any] = {
        "machine": _common.machine_info(),
        "chromium_args": CHROMIUM_ARGS,
        "viewport": VIEWPORT,
        "quiet_ms": args.quiet,
        "server": args.server,
        "backend": args.backend or "as the app draws",
        "targets": {},
    }
    logs = Path(tempfile.mkdtemp(prefix="browser-bench-logs-"))
    print(f"server logs in {logs}")
    try:
        for target in targets:
            print(f"{target.name}: {target.label}", flush=True)
            res = asyncio.run(run_target(target, args, logs))
            res["load_average_after"] = _common.load_average()
            results["targets"][target.name] = res
    finally:
        for target in targets:
            target.cleanup()
    path = _common.write_json(args.out, results)
    for name, res in results["targets"].items():
        print(f"\n{name}: {res['label']}")
        print(_common.table(["measure", "median", "bar (issue 8)", "runs"], summarise(res)))
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
