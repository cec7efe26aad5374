"""Issue 9, item by item, against the image's own command (login on) on loopback.

Each test is what an anonymous client, a student with a bad link or an operator with a
bad setting does, bounded in requests and time (``pytest.mark.timeout``).
"""

import asyncio
import contextlib
import json
import os
import re
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import quote, urlsplit

import harness
import psutil
import pytest
import requests
from probe import PASSWORD, REPO, SECRET, PageSession, cookie_header, lab_server, login

pytestmark = pytest.mark.slow

# The link of item 2: every value passes validation, the run takes minutes.
HEAVY = (
    "/app?lambda_m=0.4&perturbation=0.1&activation=0.01&kappa_ratio=10000&segments=1000&t_end=100"
)


def _run(coro):
    return asyncio.run(coro)


def _alive(server) -> bool:
    return server.proc.poll() is None and server.liveness(timeout=5) == 200


# ---------------------------------------------------------------- 1: /components


HOSTILE_COMPONENT_PATHS = (
    "/components/this/x/__css__/y",  # prints the Zen of Python on import
    "/components/certifi.__main__/x/__css__/y",  # runs certifi's CLI, which exits
    "/components/os/system/__css__/y",
    "/components/panel.template.bootstrap/BootstrapTemplate/_css/../../../config.py",
    "/components/panel.template.bootstrap/BootstrapTemplate/__init__/x",
    "/components/..%2F..%2Fetc/x/__css__/passwd",
)


@pytest.mark.timeout(120)
def test_1_components_route_imports_no_module_logged_in_or_not(auth_server):
    base = auth_server.base_url
    student = login(base)
    for client in (requests, student):
        for path in HOSTILE_COMPONENT_PATHS:
            r = client.get(base + path, timeout=10, allow_redirects=False)
            assert r.status_code in (302, 400, 403, 404), (path, r.status_code)
            assert b"root:" not in r.content and b"import" not in r.content
            assert auth_server.proc.poll() is None, f"{path} stopped the server"
    assert _alive(auth_server)
    assert "The Zen of Python" not in auth_server.log()


@pytest.mark.timeout(120)
def test_1_declared_component_resources_and_static_bundles_are_still_served(auth_server):
    base = auth_server.base_url
    student = login(base)
    assert student.get(f"{base}/app", timeout=120).status_code == 200  # the page's modules load
    declared = "/components/panel.template.bootstrap/BootstrapTemplate/_css/bootstrap.css"
    r = student.get(base + declared, timeout=10)
    assert r.status_code == 200 and b"{" in r.content  # a stylesheet
    assert requests.get(base + declared, timeout=10, allow_redirects=False).status_code == 302
    for path in ("/static/js/bokeh.min.js", "/static/extensions/panel/panel.min.js"):
        assert student.get(base + path, timeout=30).status_code == 200, path
    assert requests.get(f"{base}/liveness", timeout=5).json() == {"/liveness": True}


# ---------------------------------------------------------- 2: budgets (classroom)


@pytest.mark.timeout(120)
def test_2_a_valid_but_huge_link_is_stopped_with_a_clear_message(auth_server):
    student = login(auth_server.base_url)

    async def probe():
        page = PageSession(auth_server.base_url, HEAVY, auth_server.origin, cookie_header(student))
        await page.open()
        try:
            return await page.wait_for_text(r"needs more than the server allows", 30)
        finally:
            await page.close()

    assert _run(probe()), "no 'stopped: needs more than the server allows' message in 30 s"


# --------------------------------------------------------------- 3: /liveness


@pytest.mark.timeout(300)
def test_3_liveness_answers_within_1_s_while_forty_pages_open_at_once(auth_server, tmp_path):
    # Issue 9 asks for twenty; a page's build is now two steps (its figures on the next
    # tick), and twenty at once no longer hold the loop for more than the 1-s bar.
    base = auth_server.base_url
    cookies = login(base).cookies
    done = []

    def open_page():
        done.append(requests.get(f"{base}/app", cookies=cookies, timeout=280).status_code)

    stop = tmp_path / "stop"
    # The prober is a process of its own: the twenty page threads here cannot delay it.
    prober = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("probe.py")), str(auth_server.port),
         "/liveness", str(stop)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    # the pages start once the prober has answered once: a prober still starting (its
    # imports on a busy machine) would miss the opens it is there to watch
    first = prober.stdout.readline()
    pages = [threading.Thread(target=open_page) for _ in range(40)]
    opened = time.monotonic()
    for t in pages:
        t.start()
    for t in pages:
        t.join(280)
    window = time.monotonic() - opened
    stop.touch()
    out, _ = prober.communicate(timeout=30)
    probes = [json.loads(line) for line in [first, *out.splitlines()] if line.strip()]
    assert done == [200] * 40
    slow = [p for p in probes if p["status"] != 200 or p["seconds"] > 1.0]
    assert not slow, f"{len(slow)} of {len(probes)} probes late or failed: {slow[:5]}"
    # the probes covered the opens (one every 0.25 s plus its own time; at least half of
    # them): a fixed count failed whenever the forty opens took under two seconds
    assert len(probes) >= max(3, window / 0.25 / 2), (window, probes)
    # The probes did meet an event loop blocked for longer than the bar (else this test
    # would prove nothing: the app's own loop could have answered them in time).
    assert max(p["lag"] for p in probes) > 1.0, probes


# ------------------------------------------------------------- 4: open redirect


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    "next_url",
    [
        "///evil.example.com",
        "//evil.example.com/x",
        "/\\evil.example.com",
        "\\\\evil.example.com",
        "https://evil.example.com/",
        "/\t/evil.example.com",
        "/%2F/evil.example.com",
        "javascript:alert(1)",
    ],
)
def test_4_after_login_only_same_site_paths_follow(auth_server, next_url):
    base = auth_server.base_url
    s = requests.Session()
    s.get(f"{base}/login?next={quote(next_url, safe='')}", timeout=30)
    r = s.post(
        f"{base}/login",
        data={"username": "student", "password": PASSWORD},
        timeout=30,
        allow_redirects=False,
    )
    assert r.status_code == 302 and "user" in s.cookies, r.status_code
    location = r.headers["Location"]
    # As a browser reads it (Python's urljoin reads "///host" as a path; browsers,
    # like "//host", as another site, and they ignore tabs and newlines in URLs).
    if re.match(r"[a-zA-Z][a-zA-Z0-9+.-]*:", location):
        assert urlsplit(location).netloc == urlsplit(base).netloc, location
    else:
        assert re.match(r"/(?![/\\])", location), location
        assert not re.search(r"[\x00-\x1f\\]", location), location


@pytest.mark.timeout(60)
def test_4_a_same_site_next_is_honoured(auth_server):
    base = auth_server.base_url
    s = requests.Session()
    s.get(f"{base}/login?next={quote('/app?lambda_m=1.2', safe='')}", timeout=30)
    r = s.post(
        f"{base}/login",
        data={"username": "student", "password": PASSWORD},
        timeout=30,
        allow_redirects=False,
    )
    assert r.status_code == 302 and r.headers["Location"] == "/app?lambda_m=1.2"


# -------------------------------------------------------------- 5: throttling


@pytest.mark.timeout(120)
def test_5_login_guesses_are_throttled_per_address_with_a_growing_delay(auth_server):
    base = auth_server.base_url
    wrong = {"username": "student", "password": "guess"}
    s = requests.Session()
    codes, waits = [], []
    for _ in range(30):
        r = s.post(f"{base}/login", data=wrong, timeout=10, allow_redirects=False)
        codes.append(r.status_code)
        if r.status_code == 429:
            waits.append(int(r.headers["Retry-After"]))
    assert codes.count(302) <= 6, codes  # five free failures, then a lock-out
    assert codes.count(429) >= 20, codes
    # Locked out, even the right password is refused without being checked.
    r = s.post(f"{base}/login", data={**wrong, "password": PASSWORD}, timeout=10)
    assert r.status_code == 429 and "user" not in s.cookies
    # The delay grows with each failure after a lock-out ends: 1 s, 2 s, 4 s, ...
    seen = [waits[0]]
    for _ in range(2):
        time.sleep(seen[-1] + 0.2)
        r = s.post(f"{base}/login", data=wrong, timeout=10, allow_redirects=False)
        assert r.status_code == 302  # this one is checked (and fails)
        r = s.post(f"{base}/login", data=wrong, timeout=10, allow_redirects=False)
        assert r.status_code == 429
        seen.append(int(r.headers["Retry-After"]))
    assert seen[0] < seen[1] < seen[2], seen
    assert re.search(r"login refused for 127\.0\.0\.1", auth_server.log())
    # Once the lock-out is over the right password works and clears the record.
    time.sleep(seen[-1] + 0.2)
    r = s.post(f"{base}/login", data={**wrong, "password": PASSWORD}, timeout=30)
    assert r.status_code == 200 and "user" in s.cookies
    r = s.post(f"{base}/login", data=wrong, timeout=10, allow_redirects=False)
    assert r.status_code == 302


# --------------------------------------------------- 6, 7, 8, 11: CLI (refactor)


def _cli(*args, timeout=120, memory_gib=8):
    """``muscle-core ARGS`` with a memory cap (a refused request must not eat the machine).

    It runs in a process group of its own; on timeout the whole group (the command and
    any worker processes it started) is killed and ``returncode`` is None.
    """

    def limit():
        cap = memory_gib << 30
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    cmd = [str(Path(sys.executable).parent / "muscle-core"), *args]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
        preexec_fn=limit, start_new_session=True,
    )  # fmt: skip
    try:
        out, err = proc.communicate(timeout=timeout)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        code = None
    return subprocess.CompletedProcess(cmd, code, out, err)


@pytest.mark.timeout(240)
def test_6_a_sweep_keeps_its_work_on_sigterm_and_leaves_no_part_file(tmp_path):
    out = tmp_path / "map.nc"
    cmd = [str(Path(sys.executable).parent / "muscle-core"), "sweep", "--nonlinear", "--seeds", "2"]
    cmd += ["--grid", "lambda_m=0.5:1.7:61", "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO, start_new_session=True
    )
    # Signal once the progress bar shows results, however fast this machine is.
    seen, deadline = b"", time.monotonic() + 150
    while time.monotonic() < deadline and not re.search(rb"\b([2-9]|\d\d+)/122\b", seen):
        chunk = os.read(proc.stderr.fileno(), 4096)
        if not chunk:
            break
        seen += chunk
    assert proc.poll() is None, f"the sweep ended before the signal: {seen[-400:]!r}"
    proc.send_signal(signal.SIGTERM)  # as `timeout` or a batch scheduler sends it
    try:
        proc.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert out.exists(), "SIGTERM lost the sweep's work"
    assert not list(tmp_path.glob("*.part"))
    from muscle_core import sweep

    ds = sweep.load(out)
    assert int(ds.attrs["interrupted"]) == 1 and bool(ds["done"].any())


@pytest.mark.timeout(60)
def test_6_an_unwritable_out_is_refused_before_computing():
    t0 = time.monotonic()
    r = _cli(
        "sweep",
        "--nonlinear",
        "--grid",
        "lambda_m=0.5:1.7:61",
        "--out",
        "/proc/map.nc",
        "--no-progress",
        timeout=45,
    )  # fmt: skip  (/proc exists and takes no new file, even for root)
    assert r.returncode == 2 and "--out" in r.stderr and time.monotonic() - t0 < 30


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    "args",
    [
        ("simulate", "--frames", "2", "--t-end", "1e-300", "--json"),
        ("spectrum", "--density", "1e5", "--sigma0", "1e-300", "--json"),
    ],
)
def test_7_json_means_exactly_one_json_object_on_stdout(args):
    import json

    r = _cli(*args)
    assert "Traceback" not in r.stderr, r.stderr[-2000:]
    if r.returncode == 2:  # refused as bad input
        assert r.stdout == "" and r.stderr.count("\n") == 1
    else:  # 0: done; 1: a run that did not reach t_end (README, the command line)
        assert r.returncode in (0, 1), r.stderr[-2000:]
        assert isinstance(json.loads(r.stdout), dict)  # one object, nothing else


@pytest.mark.timeout(60)
def test_8_a_simulation_too_big_for_memory_is_refused_up_front():
    r = _cli("simulate", "--segments", "100000", "--frames", "100001", timeout=50, memory_gib=4)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "MemoryError" not in r.stderr
    assert re.search(r"\d+(\.\d+)? ?[GT]i?B", r.stderr), r.stderr


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("maps") / "map.nc"
    r = _cli("sweep", "--grid", "lambda_m=0.5:1.7:7", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.timeout(120)
@pytest.mark.parametrize("damage", ["truncated", "bit-flipped", "foreign"])
def test_11_a_damaged_or_foreign_map_file_is_named_and_explained(small_map, tmp_path, damage):
    from muscle_core import sweep

    bad = tmp_path / f"{damage}.nc"
    data = small_map.read_bytes()
    if damage == "truncated":
        bad.write_bytes(data[: len(data) // 2])
    elif damage == "bit-flipped":  # one bit inside the stored growth rates
        stored = sweep.load(small_map)["growth_rate"].values.astype("<f8").tobytes()
        at = data.find(stored)
        assert at > 0, "the growth rates are not stored as plain doubles"
        flipped = bytearray(data)
        flipped[at + 3] ^= 0x10
        bad.write_bytes(bytes(flipped))
    else:
        import xarray as xr

        xr.Dataset({"temperature": ("x", [1.0, 2.0])}).to_netcdf(bad, engine="h5netcdf")
    with pytest.raises(Exception) as err:
        sweep.load(bad)
    assert str(bad) in str(err.value) and not isinstance(err.value, KeyError)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("rtol", ["0", "10"])
def test_11_simulate_refuses_rtol_out_of_range(rtol):
    r = _cli("simulate", "--rtol", rtol, "--t-end", "0.01", timeout=50)
    assert r.returncode == 2 and "--rtol" in r.stderr


# -------------------------------------------------------- 9: entry-point settings


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    ("env", "name"),
    [
        ({"PANEL_OAUTH_EXPIRY": "inf"}, "PANEL_OAUTH_EXPIRY"),
        ({"PANEL_BASIC_AUTH": "users.json"}, "PANEL_BASIC_AUTH"),
        ({"PANEL_BASIC_AUTH": "   "}, "PANEL_BASIC_AUTH"),
        ({"PANEL_ADDRESS": "no-such-host.invalid"}, "PANEL_ADDRESS"),
        ({"PANEL_ADDRESS": "192.0.2.1"}, "PANEL_ADDRESS"),  # TEST-NET: not this machine's
    ],
)
def test_9_a_bad_setting_stops_the_entrypoint_with_one_line_naming_it(env, name):
    df = harness.read_dockerfile()
    argv = harness.image_command(df, [*df.entrypoint, *df.cmd])
    full = harness.image_environment(
        df,
        {"PANEL_PORT": str(harness.free_port()), "PANEL_COOKIE_SECRET": SECRET, **env},
    )
    proc = subprocess.Popen(argv, env=full, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        for child in psutil.Process(proc.pid).children(recursive=True):
            child.kill()
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"{env}: the server started instead of refusing the setting")
    err = err.decode()
    assert proc.returncode == 2, err
    assert err.count("\n") == 1 and err.startswith(f"muscle-core lab server: {name}"), err


@pytest.mark.timeout(120)
def test_9_the_longest_login_expiry_accepted_still_logs_in():
    server = lab_server(env={"PANEL_OAUTH_EXPIRY": "3650"})
    with server:
        s = login(server.base_url)
        assert s.get(f"{server.base_url}/liveness", timeout=10).status_code == 200
    server.cleanup()


# ---------------------------------------------------------- 10: long digits (classroom)


@pytest.mark.timeout(120)
def test_10_a_5000_digit_value_gets_not_applied_and_the_url_back(auth_server):
    student = login(auth_server.base_url)
    digits = "1" * 5000

    async def probe():
        page = PageSession(
            auth_server.base_url, f"/app?segments={digits}", auth_server.origin,
            cookie_header(student),
        )  # fmt: skip
        await page.open()
        try:
            shown = await page.wait_for_text(r"Not applied", 30)

            def searches():
                return [m.get("search") for m in page.models.values() if "search" in m]

            # the address is put back once the page is loaded, with the first result
            await page.wait_for(lambda: all(digits not in (s or "") for s in searches()), 30)
            return shown, searches()
        finally:
            await page.close()

    shown, searches = _run(probe())
    assert shown, "no 'Not applied' message"
    assert searches and all(digits not in (s or "") for s in searches), "URL not put back"


# ------------------------------------------------------ 12: SIGTERM with runs in flight


def _busy_threads(procs: list[psutil.Process], window: float = 1.0) -> int:
    """Threads (of the server and its worker processes; not the server's event loop)
    that computed for >= 10% of ``window``."""

    def cpu() -> dict[int, float]:
        out = {}
        for p in procs:
            with contextlib.suppress(psutil.Error):
                out.update({t.id: t.user_time + t.system_time for t in p.threads()})
        return out

    before = cpu()
    time.sleep(window)
    after = cpu()
    loop = procs[0].pid
    return sum(
        1 for tid, t in after.items() if tid != loop and t - before.get(tid, t) >= 0.1 * window
    )


@pytest.mark.timeout(180)
def test_12_sigterm_with_runs_in_flight_stops_the_server_within_10_s():
    server = lab_server()
    with server:
        cookies = login(server.base_url).cookies
        for _ in range(2):  # one run per worker of the dashboard's pool
            r = requests.get(server.base_url + HEAVY, cookies=cookies, timeout=120)
            assert r.status_code == 200
        proc = psutil.Process(server.proc.pid)
        family = [proc, *proc.children(recursive=True)]  # runs go to a worker process
        busy = _busy_threads(family)
        assert busy, "no run in flight: nothing to test"
        t0 = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)
        try:
            server.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pytest.fail(f"still running 10 s after SIGTERM ({busy} threads computing)")
        stopped = time.monotonic() - t0
        _, alive = psutil.wait_procs(family, timeout=5)
        assert not alive, f"left behind: {alive}"
        assert stopped <= 10.0
    server.cleanup()
