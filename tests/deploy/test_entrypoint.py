"""deploy/entrypoint.py: settings from the environment, clear refusals, no secret leaks."""

import json
import os
import re
import stat
import sys

import pytest

SECRET = "s" * 40


def _cmd(entrypoint, env, extra=()):
    settings = entrypoint.parse_settings(env)
    auth = "/run/creds.json" if settings.basic_auth else None
    return entrypoint.build_command(settings, extra, auth)


def _flag(cmd, name):
    return [cmd[i + 1] for i, a in enumerate(cmd) if a == name]


def test_defaults_build_the_documented_command(entrypoint):
    cmd = _cmd(entrypoint, {})
    # Panel's `panel serve` with the lab's routes (deploy/lab_serve.py)
    assert cmd[:3] == [sys.executable, str(entrypoint.SERVER), "serve"]
    assert cmd[3].endswith(os.sep + "app")
    assert _flag(cmd, "--address") == ["0.0.0.0"]
    assert _flag(cmd, "--port") == ["5006"]
    assert _flag(cmd, "--allow-websocket-origin") == ["localhost:5006"]
    assert _flag(cmd, "--num-procs") == ["1"] and _flag(cmd, "--num-threads") == ["4"]
    assert _flag(cmd, "--session-token-expiration") == ["300"]
    assert _flag(cmd, "--unused-session-lifetime") == ["10000"]
    assert "--liveness" in cmd and "--use-xheaders" not in cmd and "--prefix" not in cmd
    assert _flag(cmd, "--session-ids") == ["signed"]


def test_every_setting_reaches_its_flag(entrypoint):
    env = {
        "PANEL_PORT": "8080",
        "PANEL_ALLOW_WEBSOCKET_ORIGIN": "lab.example.org, lab.example.org:443 10.0.0.5:8080",
        "PANEL_NUM_PROCS": "3",
        "PANEL_NUM_THREADS": "",
        "PANEL_SESSION_TOKEN_EXPIRATION": "60",
        "PANEL_UNUSED_SESSION_LIFETIME": "5000",
        "PANEL_CHECK_UNUSED_SESSIONS": "1000",
        "PANEL_KEEP_ALIVE": "0",
        "PANEL_PREFIX": "muscle/",
        "PANEL_USE_XHEADERS": "Yes",
        "PANEL_LOG_LEVEL": "WARNING",
    }
    cmd = _cmd(entrypoint, env, ["--warm"])
    assert _flag(cmd, "--port") == ["8080"]
    assert _flag(cmd, "--allow-websocket-origin") == [
        "lab.example.org",
        "lab.example.org:443",
        "10.0.0.5:8080",
    ]

    # several processes are several servers (lab_supervisor.py), never Panel's fork
    assert _flag(cmd, "--num-procs") == ["1"] and "--num-threads" not in cmd
    assert _flag(cmd, "--session-token-expiration") == ["60"]
    assert _flag(cmd, "--check-unused-sessions") == ["1000"]
    assert _flag(cmd, "--keep-alive") == ["0"]
    assert _flag(cmd, "--prefix") == ["/muscle"]
    assert "--use-xheaders" in cmd and _flag(cmd, "--log-level") == ["warning"]
    assert cmd[-1] == "--warm"


def test_https_origin_with_port_443_admits_the_browsers_portless_origin(entrypoint):
    from bokeh.server.util import check_allowlist, create_hosts_allowlist

    cmd = _cmd(entrypoint, {"PANEL_ALLOW_WEBSOCKET_ORIGIN": "lab.example.org:443"})
    allowed = create_hosts_allowlist(_flag(cmd, "--allow-websocket-origin"), 5006)
    assert check_allowlist("lab.example.org", allowed)  # Origin: https://lab.example.org
    assert not check_allowlist("evil.example.org", allowed)


@pytest.mark.parametrize(
    ("env", "words"),
    [
        ({"PANEL_ALLOW_WEBSOCKET_ORIGIN": "*"}, ["PANEL_ALLOW_WEBSOCKET_ORIGIN", "wildcard"]),
        ({"PANEL_ALLOW_WEBSOCKET_ORIGIN": "*.example.org"}, ["wildcard"]),
        ({"PANEL_ALLOW_WEBSOCKET_ORIGIN": "https://lab.example.org"}, ["not a URL"]),
        ({"PANEL_ALLOW_WEBSOCKET_ORIGIN": " "}, ["empty"]),
        ({"PANEL_ALLOW_WEBSOCKET_ORIGIN": "lab:99999"}, ["65535"]),
        ({"PANEL_ALLOW_WEBSOCKET_ORIGIN": "bad host!"}, ["host[:port]"]),
        ({"BOKEH_ALLOW_WS_ORIGIN": "*"}, ["BOKEH_ALLOW_WS_ORIGIN"]),
        ({"PANEL_PORT": "0"}, ["PANEL_PORT", "[1, 65535]"]),
        ({"PANEL_PORT": "http"}, ["PANEL_PORT"]),
        ({"PANEL_NUM_PROCS": "-1"}, ["PANEL_NUM_PROCS"]),
        ({"PANEL_MAX_PROCS": "0"}, ["PANEL_MAX_PROCS", "[1, 64]"]),
        ({"PANEL_MAX_PROCS": "all"}, ["PANEL_MAX_PROCS"]),
        ({"PANEL_NUM_THREADS": "many"}, ["PANEL_NUM_THREADS"]),
        ({"PANEL_SESSION_TOKEN_EXPIRATION": "0"}, ["PANEL_SESSION_TOKEN_EXPIRATION"]),
        ({"PANEL_UNUSED_SESSION_LIFETIME": "10"}, ["PANEL_UNUSED_SESSION_LIFETIME", ">= 1000"]),
        ({"PANEL_USE_XHEADERS": "maybe"}, ["PANEL_USE_XHEADERS", "true/false"]),
        ({"PANEL_LOG_LEVEL": "loud"}, ["PANEL_LOG_LEVEL"]),
        ({"PANEL_PREFIX": "/a b"}, ["PANEL_PREFIX"]),
        ({"PANEL_OAUTH_EXPIRY": "0"}, ["PANEL_OAUTH_EXPIRY"]),
        ({"PANEL_OAUTH_EXPIRY": "inf"}, ["PANEL_OAUTH_EXPIRY", "(0, 3650]"]),
        ({"PANEL_OAUTH_EXPIRY": "nan"}, ["PANEL_OAUTH_EXPIRY"]),
        ({"PANEL_LIVENESS_MAX_LAG": "-1"}, ["PANEL_LIVENESS_MAX_LAG", "seconds"]),
        ({"PANEL_ADDRESS": "no-such-host.invalid"}, ["PANEL_ADDRESS", "resolve"]),
        ({"PANEL_BASIC_AUTH": "  ", "PANEL_COOKIE_SECRET": SECRET}, ["PANEL_BASIC_AUTH", "blank"]),
        (
            {"PANEL_BASIC_AUTH": "pw ", "PANEL_COOKIE_SECRET": SECRET},
            ["PANEL_BASIC_AUTH", "spaces"],
        ),
        ({"PANEL_BASIC_AUTH": "users.json", "PANEL_COOKIE_SECRET": SECRET}, ["absolute path"]),
        ({"BOKEH_SECRET_KEY": "short"}, ["BOKEH_SECRET_KEY", "32"]),
        ({"PANEL_BASIC_AUTH": "pw"}, ["PANEL_COOKIE_SECRET", "32"]),
        ({"PANEL_BASIC_AUTH": "pw", "PANEL_COOKIE_SECRET": "short"}, ["PANEL_COOKIE_SECRET"]),
        ({"PANEL_BASIC_AUTH": "/no/such/users.json", "PANEL_COOKIE_SECRET": SECRET}, ["no such"]),
    ],
)
def test_bad_settings_are_refused_by_name(entrypoint, env, words):
    with pytest.raises(entrypoint.ConfigError) as err:
        entrypoint.parse_settings(env)
    for word in words:
        assert word in str(err.value)


def test_admin_pages_need_a_login(entrypoint):
    with pytest.raises(entrypoint.ConfigError, match="PANEL_BASIC_AUTH"):
        _cmd(entrypoint, {}, ["--admin"])
    cmd = _cmd(entrypoint, {"PANEL_BASIC_AUTH": "pw", "PANEL_COOKIE_SECRET": SECRET}, ["--admin"])
    assert cmd[-1] == "--admin"


def test_a_blank_password_in_the_users_file_is_refused(entrypoint, tmp_path):
    users = tmp_path / "users.json"
    users.write_text(json.dumps({"alice": "A-1", "bob": "   "}))
    with pytest.raises(entrypoint.ConfigError, match=r"'bob'.*blank"):
        entrypoint.parse_settings({"PANEL_BASIC_AUTH": str(users), "PANEL_COOKIE_SECRET": SECRET})


def test_an_address_that_is_not_this_machines_or_a_taken_port_is_named(entrypoint):
    import socket

    settings = entrypoint.parse_settings({"PANEL_ADDRESS": "192.0.2.1"})  # TEST-NET-1
    with pytest.raises(entrypoint.ConfigError, match=re.escape("PANEL_ADDRESS='192.0.2.1'")):
        entrypoint.check_can_listen(settings)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        settings = entrypoint.parse_settings(
            {"PANEL_ADDRESS": "127.0.0.1", "PANEL_PORT": str(port)}
        )
        with pytest.raises(entrypoint.ConfigError, match=f"PANEL_PORT={port}: the port is in use"):
            entrypoint.check_can_listen(settings)


@pytest.mark.parametrize("flag", ["--dev", "--autoreload", "--show", "--dev=app"])
def test_development_flags_are_refused(entrypoint, flag):
    with pytest.raises(entrypoint.ConfigError, match="development flag"):
        _cmd(entrypoint, {}, [flag])


@pytest.mark.parametrize(
    "extra", [["--allow-websocket-origin", "*"], ["--allow-websocket-origin=*:5006"]]
)
def test_wildcard_origin_in_extra_arguments_is_refused(entrypoint, extra):
    with pytest.raises(entrypoint.ConfigError, match="wildcard"):
        _cmd(entrypoint, {}, extra)


def test_main_reports_bad_input_on_stderr_with_status_2(entrypoint, capsys):
    assert entrypoint.main([], {"PANEL_NUM_PROCS": "two"}) == 2
    err = capsys.readouterr().err
    assert err.startswith("muscle-core lab server: PANEL_NUM_PROCS='two'")
    assert err.count("\n") == 1


def test_several_processes_are_several_single_process_servers(entrypoint, capsys):
    assert entrypoint.main(["--print-command"], {"PANEL_NUM_PROCS": "3"}) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["servers"]) == 3 and out["nginx"]["listen"] == "0.0.0.0:5006"
    for cmd in out["servers"]:
        assert _flag(cmd, "--address") == ["127.0.0.1"] and _flag(cmd, "--num-procs") == ["1"]
        assert "--use-xheaders" in cmd  # the client's address comes from nginx
    with pytest.raises(entrypoint.ConfigError, match="PANEL_NUM_PROCS"):
        _cmd(entrypoint, {}, ["--num-procs", "2"])


@pytest.mark.parametrize("procs", ["1", "3"])
def test_print_command_leaves_secrets_out(entrypoint, capsys, procs):
    env = {"PANEL_BASIC_AUTH": "Top-Secret", "PANEL_COOKIE_SECRET": SECRET}
    assert entrypoint.main(["--print-command"], {**env, "PANEL_NUM_PROCS": procs}) == 0
    out = capsys.readouterr().out
    assert "Top-Secret" not in out and SECRET not in out
    printed = json.loads(out)
    for argv in printed.get("servers", [printed.get("argv")]):
        assert "--basic-auth" in argv


def test_password_goes_to_a_private_file_not_the_command_line(entrypoint):
    path = entrypoint.write_password_file("Mixed Case Pass")
    try:
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
        assert stat.S_IMODE(os.stat(os.path.dirname(path)).st_mode) == 0o700
        with open(path, encoding="utf-8") as fh:
            assert json.load(fh) == "Mixed Case Pass"
    finally:
        os.remove(path)
        os.rmdir(os.path.dirname(path))
    settings = entrypoint.parse_settings(
        {"PANEL_BASIC_AUTH": "Mixed Case Pass", "PANEL_COOKIE_SECRET": SECRET}
    )
    cmd = entrypoint.build_command(settings, (), "/tmp/x/basic-auth.json")
    assert "Mixed Case Pass" not in " ".join(cmd)
    assert _flag(cmd, "--basic-auth") == ["/tmp/x/basic-auth.json"]


def test_users_file_is_checked_and_passed_by_path(entrypoint, tmp_path):
    good = tmp_path / "users.json"
    good.write_text(json.dumps({"alice": "A-1", "bob": "B-2"}))
    s = entrypoint.parse_settings({"PANEL_BASIC_AUTH": str(good), "PANEL_COOKIE_SECRET": SECRET})
    assert s.basic_auth == str(good) and s.basic_auth_is_file
    for bad in ("[1, 2]", "{}", '{"alice": 3}', "not json"):
        f = tmp_path / "bad.json"
        f.write_text(bad)
        with pytest.raises(entrypoint.ConfigError, match="PANEL_BASIC_AUTH"):
            entrypoint.parse_settings({"PANEL_BASIC_AUTH": str(f), "PANEL_COOKIE_SECRET": SECRET})


def test_server_environment_drops_what_became_flags(entrypoint):
    env = {
        "PANEL_BASIC_AUTH": "pw",
        "PANEL_NUM_THREADS": "4",
        "PANEL_COOKIE_SECRET": SECRET,
        "HOME": "/home/muscle",
    }
    child = entrypoint.child_environment(env)
    assert "PANEL_BASIC_AUTH" not in child and "PANEL_NUM_THREADS" not in child
    assert child["PANEL_COOKIE_SECRET"] == SECRET  # Panel reads it from the environment
    assert child["HOME"] == "/home/muscle" and child["PANEL_OAUTH_EXPIRY"] == "1"


def test_session_tokens_are_signed_with_a_given_or_a_random_key(entrypoint):
    given = entrypoint.child_environment({"BOKEH_SECRET_KEY": SECRET})
    assert given["BOKEH_SECRET_KEY"] == SECRET
    a = entrypoint.child_environment({})["BOKEH_SECRET_KEY"]
    b = entrypoint.child_environment({})["BOKEH_SECRET_KEY"]
    assert len(a) >= 32 and a != b


@pytest.mark.parametrize(
    "cpu_max, cap",
    [(None, None), ("max 100000\n", None), ("150000 100000\n", 2), ("50000 100000\n", 1)],
)
def test_num_procs_0_counts_the_cores_the_container_may_use(entrypoint, tmp_path, cpu_max, cap):
    # docker --cpus writes a cgroup v2 quota, --cpuset-cpus the affinity; neither lowers
    # os.cpu_count()
    path = tmp_path / "cpu.max"
    if cpu_max is not None:
        path.write_text(cpu_max, encoding="ascii")
    affinity = len(os.sched_getaffinity(0))
    expected = affinity if cap is None else min(affinity, cap)
    assert entrypoint.usable_cores(str(path)) == expected


GIB = 1 << 30


@pytest.mark.parametrize(
    "cpu_max, memory_max, available, cap",
    [
        (None, None, 24 * GIB, None),  # this machine: the cores decide
        ("max 100000\n", "max\n", 24 * GIB, None),
        ("50000 100000\n", None, 24 * GIB, 1),  # --cpus 0.5
        (None, f"{5 * GIB // 2}\n", 24 * GIB, 2),  # --memory 2.5g: 512 MiB, then a GiB each
        (None, f"{2 * GIB}\n", 24 * GIB, 1),
        (None, None, GIB // 2, 1),  # never none
        (None, None, None, None),  # no meminfo: the cores decide
    ],
)
def test_num_procs_auto_is_one_per_core_and_gib(
    entrypoint, tmp_path, monkeypatch, cpu_max, memory_max, available, cap
):
    monkeypatch.setattr(entrypoint.os, "sched_getaffinity", lambda pid: set(range(16)))
    cpu, mem, info = tmp_path / "cpu.max", tmp_path / "memory.max", tmp_path / "meminfo"
    if cpu_max is not None:
        cpu.write_text(cpu_max, encoding="ascii")
    if memory_max is not None:
        mem.write_text(memory_max, encoding="ascii")
    if available is not None:
        info.write_text(
            f"MemTotal: {64 * GIB // 1024} kB\nMemAvailable: {available // 1024} kB\n",
            encoding="ascii",
        )
    none = (str(tmp_path / "no-v1"), str(tmp_path / "no-v1" / "memory.limit_in_bytes"))
    settings = entrypoint.parse_settings({"PANEL_NUM_PROCS": "auto", "PANEL_MAX_PROCS": "8"})
    assert settings.num_procs is None
    n, why = entrypoint.process_count(settings, str(cpu), str(mem), str(info), none)
    assert n == (8 if cap is None else cap)  # 16 cores, at most PANEL_MAX_PROCS
    cores = 1 if cpu_max == "50000 100000\n" else 16
    assert why.startswith(f"PANEL_NUM_PROCS=auto: {cores} usable core(s)")
    assert why.endswith(
        f"{n} process(es) (one per core, at most one per GiB beyond 512 MiB and PANEL_MAX_PROCS=8)"
    )
    # the image's default: auto, at most two processes
    default = entrypoint.parse_settings({})
    assert (default.num_procs, default.max_procs) == (None, 2)
    two, _ = entrypoint.process_count(default, str(cpu), str(mem), str(info), none)
    assert two == min(n, 2)
    # an explicit number is taken as it is, with no reason printed
    three = entrypoint.parse_settings({"PANEL_NUM_PROCS": "3"})
    assert entrypoint.process_count(three, str(cpu), str(mem), str(info), none) == (3, "")


@pytest.mark.parametrize(
    "quota, period, limit, cap",
    [
        ("-1", "100000", str(1 << 63), 8),  # cgroup v1 without limits (2^63 - 4096 in fact)
        ("150000", "100000", str(1 << 63), 2),  # --cpus 1.5
        ("-1", "100000", str(3 * GIB), 2),  # --memory 3g
    ],
)
def test_num_procs_auto_reads_cgroup_v1_limits(
    entrypoint, tmp_path, monkeypatch, quota, period, limit, cap
):
    monkeypatch.setattr(entrypoint.os, "sched_getaffinity", lambda pid: set(range(16)))
    v1_cpu, v1_mem = tmp_path / "cpu", tmp_path / "memory"
    v1_cpu.mkdir()
    v1_mem.mkdir()
    (v1_cpu / "cpu.cfs_quota_us").write_text(quota + "\n", encoding="ascii")
    (v1_cpu / "cpu.cfs_period_us").write_text(period + "\n", encoding="ascii")
    (v1_mem / "memory.limit_in_bytes").write_text(limit + "\n", encoding="ascii")
    info = tmp_path / "meminfo"
    info.write_text(f"MemAvailable: {64 * GIB // 1024} kB\n", encoding="ascii")
    missing = str(tmp_path / "no-v2")
    settings = entrypoint.parse_settings({"PANEL_NUM_PROCS": "auto", "PANEL_MAX_PROCS": "8"})
    cgroup_v1 = (str(v1_cpu), str(v1_mem / "memory.limit_in_bytes"))
    n, _ = entrypoint.process_count(settings, missing, missing, str(info), cgroup_v1)
    assert n == cap


def test_num_procs_auto_without_nginx_is_one_process(entrypoint, capsys, monkeypatch):
    monkeypatch.setattr(entrypoint, "find_nginx", lambda: None)
    monkeypatch.setattr(entrypoint, "process_count", lambda settings: (2, "auto: 2"))
    assert entrypoint.main(["--print-command"], {"PANEL_NUM_PROCS": "AUTO"}) == 0
    assert "argv" in json.loads(capsys.readouterr().out)
    ran = []
    monkeypatch.setattr(entrypoint, "check_can_listen", lambda settings: None)
    monkeypatch.setattr(entrypoint.os, "execve", lambda *a: ran.append(a))
    assert entrypoint.main([], {"PANEL_NUM_PROCS": "auto"}) == 0
    assert len(ran) == 1  # one server, run in place
    assert "auto: 2; nginx is not installed, so one process" in capsys.readouterr().out
    monkeypatch.setattr(entrypoint, "process_count", lambda settings: (2, ""))
    assert entrypoint.main([], {"PANEL_NUM_PROCS": "2"}) == 2  # asked for: refused
    err = capsys.readouterr().err
    assert "PANEL_NUM_PROCS=2" in err and "nginx is not installed" in err
    # --print-command prints the servers all the same, and says that running is refused
    assert entrypoint.main(["--print-command"], {"PANEL_NUM_PROCS": "2"}) == 0
    printed = capsys.readouterr()
    assert len(json.loads(printed.out)["servers"]) == 2
    assert "nginx is not installed (apt-get install nginx) (run here: refused)" in printed.err
    with pytest.raises(entrypoint.ConfigError, match=r"\[0, 64\], or auto"):
        entrypoint.parse_settings({"PANEL_NUM_PROCS": "65"})
