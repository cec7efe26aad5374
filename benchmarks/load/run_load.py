"""Load and soak benchmarks of the lab image's server (loopback only, bounded).

    .venv/bin/python benchmarks/load/run_load.py all          # ~3-4 minutes
    .venv/bin/python benchmarks/load/run_load.py page --pages 10
    .venv/bin/python benchmarks/load/run_load.py concurrent --sessions 20 --duration 30
    .venv/bin/python benchmarks/load/run_load.py churn --sessions 200 --wave 10
    .venv/bin/python benchmarks/load/run_load.py disconnect --clients 5

Every scenario starts the Dockerfile's command (deploy/entrypoint.py with the
image's ENV; port and origin moved to a free loopback port) plus the session-count
probe (server_probe.py as --setup), drives it with browser-less Bokeh clients
(harness.BokehSession) and writes benchmarks/results/load_<scenario>.json.

page        the cost of opening one page: P pages opened one after another (each left
            open), each's wall time split into GET (the server runs the app and
            renders the HTML), websocket connect and PULL-DOC (the server serialises
            the document), the server's own GET time from its access log, and the
            server CPU seconds the page cost (idle CPU subtracted). The first page of
            a fresh server (imports, first computations) is reported apart.
concurrent  N sessions, each moving a random slider to a random on-grid value,
            waiting for the answer, pausing a random think time, for D seconds.
            An update is *answered* when the server has sent the content patch(es)
            that follow it (text, plot data; spinner/style patches do not count);
            latency = send -> last content patch of that burst, the burst being
            over after `settle` s of quiet (the settle wait itself is not counted).
churn       S sessions opened and closed, W at a time, each making one answered
            update; server RSS before (after a warm-up) and after the server's own
            cleanup has destroyed them; Bokeh's session count must return to 0.
            With --env MUSCLE_LOAD_PROBE_OBJECTS=1 the server also counts its live
            Document/Dashboard/Figure objects (slow: for diagnosing retained memory).
disconnect  clients that drop their TCP connection while their update is being
            computed (after the busy patch, before the answer); the server must
            stay live, serve a new session and clean the dropped ones up.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import platform
import re
import sys
import threading
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from harness import (
    RELEASE,
    REPO,
    BokehSession,
    LabServer,
    ProtocolFailure,
    percentile,
    slider_value,
)

RESULTS = REPO / "benchmarks" / "results"
MB = 1024 * 1024


def _r(x: float | None, nd: int = 3) -> float | None:
    return None if x is None else round(x, nd)


class Sampler:
    """Server RSS and CPU every `period` s in a thread (psutil), for the peaks."""

    def __init__(self, server: LabServer, period: float = 0.5) -> None:
        self.server = server
        self.period = period
        self.rss: list[tuple[float, int]] = []
        self.cpu: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.rss.append((time.time(), self.server.rss_bytes()))
                self.cpu.append((time.time(), self.server.cpu_seconds()))
            except psutil.Error:
                pass
            self._stop.wait(self.period)

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def cpu_percent(self) -> float | None:
        if len(self.cpu) < 2:
            return None
        (t0, c0), (t1, c1) = self.cpu[0], self.cpu[-1]
        return 100.0 * (c1 - c0) / (t1 - t0)

    def peak_rss_mb(self) -> float | None:
        return max(r for _, r in self.rss) / MB if self.rss else None


def _git(*args: str) -> str | None:
    import subprocess

    try:
        out = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=10)
    except OSError:
        return None
    return out.stdout.strip() or None


def _environment(server: LabServer) -> dict[str, Any]:
    return {
        "commit": _git("rev-parse", "--short", "HEAD"),
        "app_commit": _git("log", "-1", "--format=%h %s", "--", "app"),
        "app_dirty": bool(_git("status", "--porcelain", "--", "app")),
        "python": platform.python_version(),
        "cpus": psutil.cpu_count(),
        "load_average_at_start": [round(x, 2) for x in psutil.getloadavg()],
        "server_command": server.argv[1:],
        "server_settings": {
            k: v
            for k, v in sorted(server.env.items())
            if k.startswith("PANEL_") and "AUTH" not in k
        },
    }


async def _one_update(
    session: BokehSession, rng: np.random.Generator, settle: float, timeout: float
):
    if not session.sliders:
        raise ProtocolFailure("the document has no slider to move")
    slider = session.sliders[int(rng.integers(0, len(session.sliders)))]
    value = slider_value(slider, rng)
    # the position and its release in one message, as a browser sends a click on the
    # track: an app may take a move without its release for part of a drag
    answer = await session.set_and_wait(
        slider.id, "value", value, settle=settle, timeout=timeout, also=RELEASE
    )
    slider.value = value
    return slider.title, value, answer


async def _warm_up(server: LabServer) -> None:
    s = BokehSession(server.base_url, origin=server.origin)
    await s.open(timeout=120)
    await _one_update(s, np.random.default_rng(0), 0.25, 120)
    await s.close()


# ------------------------------------------------------------------------------- page

_GET_LOG = re.compile(r"200 GET /app\S* \([^)]*\) ([0-9.]+)ms")


def _get_times_ms(server: LabServer) -> list[float]:
    """The server's own duration of every GET of the page (tornado's access log)."""
    return [float(m[1]) for m in _GET_LOG.finditer(server.log())]


async def _open_measured(server: LabServer, idle_rate: float, quiet: float):
    """Open one session; (session, wall s, server CPU s the page cost)."""
    cpu0, t0 = server.cpu_seconds(), time.perf_counter()
    s = BokehSession(server.base_url, origin=server.origin)
    await s.open(timeout=300)
    # The page's work ends after document_ready: Panel's onload callbacks (the URL
    # rewrite) run then. Wait `quiet` s, then subtract the idle CPU of that time.
    await asyncio.sleep(quiet)
    cpu = server.cpu_seconds() - cpu0 - idle_rate * (time.perf_counter() - t0)
    return s, cpu


async def _page(server, pages, quiet):
    t0 = time.perf_counter()
    first, first_cpu = await _open_measured(server, 0.0, quiet)
    first_wall = first.open_seconds
    await first.close()
    await asyncio.sleep(1.0)
    cpu0, t1 = server.cpu_seconds(), time.perf_counter()
    await asyncio.sleep(3.0)
    idle_rate = (server.cpu_seconds() - cpu0) / (time.perf_counter() - t1)
    n_get = len(_get_times_ms(server))
    rows, sessions = [], []
    for _ in range(pages):
        s, cpu = await _open_measured(server, idle_rate, quiet)
        sessions.append(s)
        rows.append(
            {
                "wall_s": _r(s.open_seconds),
                "get_s": _r(s.get_seconds),
                "connect_s": _r(s.connect_seconds),
                "pull_s": _r(s.pull_seconds),
                "server_cpu_s": _r(cpu),
                "models": len(s.models),
            }
        )
    get_ms = _get_times_ms(server)[n_get:]
    for row, ms in zip(rows, get_ms, strict=False):
        row["server_get_s"] = _r(ms / 1e3)
    for s in sessions:
        await s.close()

    def med(key: str) -> float | None:
        return _r(percentile([r[key] for r in rows if r.get(key) is not None], 50))

    return {
        "pages": pages,
        "quiet_after_open_s": quiet,
        "first_page_wall_s": _r(first_wall),
        "first_page_server_cpu_s": _r(first_cpu),
        "server_idle_cpu_percent": _r(100 * idle_rate, 1),
        "page_wall_s_p50": med("wall_s"),
        "page_get_s_p50": med("get_s"),
        "page_server_get_s_p50": med("server_get_s"),
        "page_connect_s_p50": med("connect_s"),
        "page_pull_s_p50": med("pull_s"),
        "page_server_cpu_s_p50": med("server_cpu_s"),
        "page_server_cpu_s_max": _r(max(r["server_cpu_s"] for r in rows)),
        "document_models": rows[0]["models"] if rows else None,
        "pages_detail": rows,
        "scenario_wall_s": _r(time.perf_counter() - t0, 1),
        "load_average_at_end": [round(x, 2) for x in psutil.getloadavg()],
    }


# ------------------------------------------------------------------------- concurrent


async def _concurrent(server, sessions, duration, think, settle, timeout, seed):
    await _warm_up(server)
    clients = [BokehSession(server.base_url, origin=server.origin) for _ in range(sessions)]
    t_open = time.perf_counter()
    await asyncio.gather(*(c.open(timeout=300) for c in clients))
    open_wall = time.perf_counter() - t_open
    records: list[dict[str, Any]] = []

    async def user(i: int, client: BokehSession) -> None:
        rng = np.random.default_rng(seed + i)
        end = time.perf_counter() + duration
        while time.perf_counter() < end:
            title, value, a = await _one_update(client, rng, settle, timeout)
            records.append(
                {
                    "session": i,
                    "slider": title,
                    "value": value,
                    "latency": a.latency,
                    "answer": a.kind,
                    "idle": a.idle,
                    "acknowledged": a.acknowledged,
                    "first_event": a.first_event,
                }
            )
            await asyncio.sleep(float(rng.uniform(*think)))

    client_cpu0 = sum(psutil.Process().cpu_times()[:2])
    t0 = time.perf_counter()
    with Sampler(server) as sampler:
        await asyncio.gather(*(user(i, c) for i, c in enumerate(clients)))
        wall = time.perf_counter() - t0
    client_cpu = sum(psutil.Process().cpu_times()[:2]) - client_cpu0
    for c in clients:
        await c.close()
    lat = [r["latency"] for r in records if r["latency"] is not None]
    answered = sum(r["answer"] != "none" for r in records)
    idle = [r["idle"] for r in records if r["answer"] == "idle"]
    per_session = np.bincount([r["session"] for r in records], minlength=sessions)
    return {
        "sessions": sessions,
        "duration_s": duration,
        "think_s": list(think),
        "settle_s": settle,
        "answer_rule": (
            f"change of a model with css class {'/'.join(clients[0].answer_css)}"
            if clients[0].answer_ids
            else "last content patch of the burst"
        ),
        "answer_timeout_s": timeout,
        "sliders_per_session": len(clients[0].sliders),
        "open_all_wall_s": _r(open_wall),
        "open_s_p50": _r(percentile([c.open_seconds for c in clients], 50)),
        "open_s_max": _r(max(c.open_seconds for c in clients)),
        "updates_sent": len(records),
        "updates_answered": answered,
        "answered_with_content": len(lat),
        "answered_unchanged_busy_to_idle": sum(r["answer"] == "idle" for r in records),
        "updates_acknowledged": sum(r["acknowledged"] for r in records),
        "all_answered": answered == len(records) and len(records) > 0,
        "updates_per_s": _r(len(records) / wall, 2),
        "updates_per_session_min": int(per_session.min()),
        "updates_per_session_max": int(per_session.max()),
        "latency_s_p50": _r(percentile(lat, 50)),
        "latency_s_p95": _r(percentile(lat, 95)),
        "latency_s_p99": _r(percentile(lat, 99)),
        "latency_s_max": _r(max(lat) if lat else None),
        # Unchanged result: no content to send; answered when Panel's busy indicator
        # returned to idle. That indicator is server-wide (panel.state.busy), so this
        # is the wait for the whole server to be idle, not this update's latency.
        "unchanged_wait_for_server_idle_s_p50": _r(percentile(idle, 50)),
        "unchanged_wait_for_server_idle_s_p95": _r(percentile(idle, 95)),
        "server_cpu_percent": _r(sampler.cpu_percent(), 1),
        "server_rss_peak_mb": _r(sampler.peak_rss_mb(), 1),
        "client_cpu_percent": _r(100 * client_cpu / wall, 1),
        "load_average_at_end": [round(x, 2) for x in psutil.getloadavg()],
        "unanswered": [r for r in records if r["answer"] == "none"][:20],
    }


# ------------------------------------------------------------------------------ churn


async def _churn(server, sessions, wave, settle, cleanup_timeout, seed, warm_waves=2):
    rng = np.random.default_rng(seed)
    # Warm-up: imports, first documents, the allocator's first arenas, and the peak
    # of sessions alive at once that the churn itself reaches (a closed session lives
    # on for the unused-session lifetime, so wave k+1 overlaps wave k: two waves). The
    # RSS after one session is kept too ("cold"): the growth from there includes the
    # memory of those concurrently live sessions, which the allocator keeps.
    await _warm_up(server)
    rss_cold = server.rss_bytes()
    for _ in range(warm_waves):
        await _churn_wave(server, wave, rng, settle)
    warm = await asyncio.to_thread(server.wait_sessions, 0, cleanup_timeout)
    rss_before = server.rss_bytes()
    malloc_before = _last_record(server, "malloc")
    trajectory = [(0, round(rss_before / MB, 1))]
    done = 0
    failures = 0
    why: list[str] = []
    t0 = time.perf_counter()
    t0_wall = time.time()
    with Sampler(server) as sampler:
        while done < sessions:
            n = min(wave, sessions - done)
            failures += await _churn_wave(server, n, rng, settle, why)
            done += n
            trajectory.append((done, round(server.rss_bytes() / MB, 1)))
        churn_wall = time.perf_counter() - t0
        peak_count = _peak_sessions(server, since=t0_wall)
        t_clean = time.perf_counter()
        after = await asyncio.to_thread(server.wait_sessions, 0, cleanup_timeout)
        cleanup_wait = time.perf_counter() - t_clean
    await asyncio.sleep(2)  # let the destroyed documents' last callbacks finish
    rss_after = server.rss_bytes()
    malloc_after = _last_record(server, "malloc")
    objects = None
    if server.env.get("MUSCLE_LOAD_PROBE_OBJECTS") == "1":
        await asyncio.sleep(12)  # one more object count, after the cleanup
        objects = _last_record(server, "objects")
    growth = (rss_after - rss_before) / MB
    tail = [mb for done_, mb in trajectory if done_ >= sessions // 2]
    return {
        "sessions": sessions,
        "warm_up_waves": warm_waves,
        "rss_cold_mb": _r(rss_cold / MB, 1),
        "rss_growth_from_cold_mb": _r((rss_after - rss_cold) / MB, 1),
        "rss_growth_second_half_mb": _r(tail[-1] - tail[0], 1) if tail else None,
        "wave": wave,
        "failed_sessions": failures,
        "failures": why,
        "churn_wall_s": _r(churn_wall, 1),
        "warm_up_cleaned": warm,
        "peak_session_count": peak_count,
        "sessions_after_cleanup": after,
        "cleaned_up": bool(after and after["sessions"] == 0),
        "cleanup_wait_s": _r(cleanup_wait, 1),
        "rss_before_mb": _r(rss_before / MB, 1),
        "rss_after_mb": _r(rss_after / MB, 1),
        "rss_peak_mb": _r(sampler.peak_rss_mb(), 1),
        "rss_growth_mb": _r(growth, 1),
        "rss_growth_within_50mb": growth <= 50,
        "rss_by_sessions_done_mb": trajectory,
        "live_objects_after_cleanup": objects,
        "malloc_before": malloc_before,
        "malloc_after": malloc_after,
    }


def _last_record(server: LabServer, key: str) -> dict[str, Any] | None:
    """The probe's latest record of kind ``key`` ("objects", "malloc", "tracemalloc")."""
    last = None
    for line in server.probe_file.read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        if key in rec:
            last = rec[key]
    return last


def _peak_sessions(server: LabServer, since: float) -> int | None:
    """Largest session count of /app the server reported since `since` (epoch s)."""
    counts = []
    for line in server.probe_file.read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        if rec.get("app") == "/app" and rec["time"] >= since:
            counts.append(rec["sessions"])
    return max(counts, default=None)


async def _churn_rounds(server, rounds, **kw):
    """The churn `rounds` times on one server: the first is the bar, later ones show
    whether memory keeps growing (a leak) or stays at the first round's high-water mark."""
    first = await _churn(server, **kw)
    later = []
    for i in range(1, rounds):
        kw["seed"] = kw.get("seed", 0) + 1000 * i
        r = await _churn(server, **kw)
        keys = ("rss_before_mb", "rss_after_mb", "rss_growth_mb", "cleaned_up")
        keys += ("failed_sessions", "peak_session_count")
        later.append({k: r[k] for k in keys})
    first["later_rounds"] = later
    return first


async def _churn_wave(server, n, rng, settle, why: list[str] | None = None) -> int:
    """Open ``n`` sessions at once, one update each, close them: how many failed (and in
    ``why``, what each failure was: an exception, or the update that got no answer)."""

    async def one() -> bool | str:
        s = BokehSession(server.base_url, origin=server.origin)
        try:
            await s.open(timeout=120)
            title, value, a = await _one_update(s, rng, settle, 60)
            return True if a.answered else f"no answer to {title} = {value!r}: {a}"
        finally:
            await s.close()

    results = await asyncio.gather(*(one() for _ in range(n)), return_exceptions=True)
    failed = [r for r in results if r is not True]
    if why is not None:
        why.extend(r if isinstance(r, str) else f"{type(r).__name__}: {r}" for r in failed)
    return len(failed)


# ------------------------------------------------------------------------- disconnect


async def _disconnect(server, clients, cleanup_timeout, seed):
    rng = np.random.default_rng(seed)
    await _warm_up(server)
    dropped = []
    for k in range(clients):
        s = BokehSession(server.base_url, origin=server.origin)
        await s.open(timeout=120)
        # the slowest update there is: N near its top (a run and a map not cached yet),
        # so that the drop lands while the server computes
        slider = next((x for x in s.sliders if x.title.startswith("N")), None)
        if slider is None:
            slider = s.sliders[int(rng.integers(0, len(s.sliders)))]
            value = slider_value(slider, rng)
        else:
            value = slider.end - k * slider.step
        s.drain()
        sent, _ = await s.change(slider.id, "value", value, RELEASE)
        busy, answered = await s.wait_busy(timeout=30)
        s.abort()
        dropped.append(
            {
                "dropped_after_s": _r(time.perf_counter() - sent),
                "busy_seen": busy,
                "answer_already_in": answered,
            }
        )
    t_drop = time.perf_counter()
    live = []
    for _ in range(5):
        t = time.perf_counter()
        code = server.liveness(timeout=10)
        live.append({"status": code, "seconds": _r(time.perf_counter() - t)})
        await asyncio.sleep(0.2)
    fresh = BokehSession(server.base_url, origin=server.origin)
    await fresh.open(timeout=120)
    _, _, answer = await _one_update(fresh, rng, 0.25, 60)
    await fresh.close()
    after = await asyncio.to_thread(server.wait_sessions, 0, cleanup_timeout)
    cleanup_s = time.perf_counter() - t_drop
    cpu0, t0 = server.cpu_seconds(), time.perf_counter()
    await asyncio.sleep(3)
    idle_cpu = 100 * (server.cpu_seconds() - cpu0) / (time.perf_counter() - t0)
    log = server.log()
    return {
        "clients_dropped": clients,
        "drops": dropped,
        "dropped_while_busy": sum(d["busy_seen"] and not d["answer_already_in"] for d in dropped),
        "liveness_after_drop": live,
        "live": all(x["status"] == 200 for x in live),
        "new_session_answered": answer.answered,
        "new_session_latency_s": _r(answer.latency),
        "sessions_after_cleanup": after,
        "cleaned_up": bool(after and after["sessions"] == 0),
        "drop_to_cleanup_s": _r(cleanup_s, 1),
        "server_cpu_percent_idle_after": _r(idle_cpu, 1),
        "server_log_tracebacks": log.count("Traceback"),
        "server_log_error_lines": sum(
            1 for line in log.splitlines() if " ERROR" in line or "ERROR:" in line
        ),
        "server_alive": server.proc.poll() is None,
    }


# ------------------------------------------------------------------------------- main


def _run(name: str, coro_factory, env: dict[str, str], out: Path | None) -> dict[str, Any]:
    server = LabServer(env=env, probe=True)
    with server:
        meta = _environment(server)
        t0 = time.time()
        result = asyncio.run(coro_factory(server))
    result["server_exit_code"] = server.proc.returncode
    doc = {
        "benchmark": f"load_{name}",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(t0)),
        "environment": meta,
        "result": result,
    }
    server.cleanup()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def _print(doc: dict[str, Any]) -> None:
    print(f"\n== {doc['benchmark']}  ({doc['command']})")
    for k, v in doc["result"].items():
        if isinstance(v, list) and len(v) > 6:
            v = f"[{len(v)} items]"
        print(f"  {k:32s} {v}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("scenario", choices=["page", "concurrent", "churn", "disconnect", "all"])
    p.add_argument("--pages", type=int, default=10)
    p.add_argument("--quiet", type=float, default=1.0, help="page: s of quiet after open")
    p.add_argument("--sessions", type=int, default=None)
    p.add_argument("--duration", type=float, default=30.0)
    p.add_argument("--think", type=float, nargs=2, default=(0.2, 1.0), metavar=("MIN", "MAX"))
    p.add_argument("--settle", type=float, default=0.25)
    p.add_argument("--timeout", type=float, default=30.0, help="seconds an answer may take")
    p.add_argument("--wave", type=int, default=10)
    p.add_argument("--rounds", type=int, default=1, help="churn repeated on one server")
    p.add_argument("--clients", type=int, default=5)
    p.add_argument("--cleanup-timeout", type=float, default=90.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="server setting, as docker run -e (e.g. PANEL_NUM_THREADS=)",
    )
    p.add_argument("--tag", default="", help="suffix of the result file name")
    p.add_argument("--no-save", action="store_true")
    a = p.parse_args(argv)
    for kv in a.env:
        if "=" not in kv:
            p.error(f"--env {kv!r}: expected NAME=VALUE")
    env = dict(kv.split("=", 1) for kv in a.env)
    tag = f"_{a.tag}" if a.tag else ""

    def out(name: str) -> Path | None:
        return None if a.no_save else RESULTS / f"load_{name}{tag}.json"

    ok = True
    todo = ["page", "concurrent", "churn", "disconnect"] if a.scenario == "all" else [a.scenario]
    for name in todo:
        if name == "page":
            doc = _run(name, partial(_page, pages=a.pages, quiet=a.quiet), env, out(name))
        elif name == "concurrent":
            scenario = partial(
                _concurrent,
                sessions=a.sessions or 20,
                duration=a.duration,
                think=tuple(a.think),
                settle=a.settle,
                timeout=a.timeout,
                seed=a.seed,
            )
            doc = _run(name, scenario, env, out(name))
            ok &= doc["result"]["all_answered"]
        elif name == "churn":
            scenario = partial(
                _churn_rounds,
                rounds=a.rounds,
                sessions=a.sessions or 200,
                wave=a.wave,
                settle=a.settle,
                cleanup_timeout=a.cleanup_timeout,
                seed=a.seed,
            )
            doc = _run(name, scenario, env, out(name))
            r = doc["result"]
            ok &= r["cleaned_up"] and r["rss_growth_within_50mb"] and r["failed_sessions"] == 0
            ok &= all(x["cleaned_up"] and x["failed_sessions"] == 0 for x in r["later_rounds"])
        else:
            scenario = partial(
                _disconnect, clients=a.clients, cleanup_timeout=a.cleanup_timeout, seed=a.seed
            )
            doc = _run(name, scenario, env, out(name))
            r = doc["result"]
            ok &= r["live"] and r["new_session_answered"] and r["cleaned_up"] and r["server_alive"]
        _print(doc)
    print("\nall bars met" if ok else "\nSOME BARS NOT MET (see above)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
