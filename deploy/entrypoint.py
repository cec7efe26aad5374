"""Entry point of the lab image: build the ``panel serve app`` command from the environment.

Every setting of the lab deployment is an environment variable (defaults in the
Dockerfile's ``ENV``, the same ones as in ``DEFAULTS`` below). This script checks
them, turns them into ``panel serve`` flags and replaces itself with the server
process (``os.execve``), so the server is PID 1 in the container and receives
``docker stop``'s SIGTERM directly.

Environment variables
---------------------
PANEL_PORT                     port to listen on (default 5006)
PANEL_ADDRESS                  address to bind (default 0.0.0.0)
PANEL_ALLOW_WEBSOCKET_ORIGIN   comma-separated host[:port] list that may open the
                               websocket (default localhost:5006); ``*`` is refused;
                               host:443 also admits the port-less https://host
PANEL_NUM_PROCS                server processes (default auto): ``auto`` = one per core the
                               container may use (usable_cores()), at most one per GiB of
                               the memory it may use beyond 512 MiB (usable_memory()) and
                               at most PANEL_MAX_PROCS; 0 = one per usable core; or a
                               number in [1, 64]. Without nginx, auto is one. More than one:
                               that many single-process servers on loopback ports behind
                               nginx on PANEL_PORT, each browser kept on one of them
                               (deploy/lab_supervisor.py)
PANEL_MAX_PROCS                the most processes auto starts (default 2, in [1, 64]):
                               two serve a class of 60 on two cores (README, Capacity)
PANEL_NUM_THREADS              threads per process that run callbacks (default 4;
                               0 = Python's default pool size; empty = no pool)
PANEL_SESSION_TOKEN_EXPIRATION seconds a new session token may be used (default 300)
PANEL_UNUSED_SESSION_LIFETIME  ms a session without connections is kept (default 10000)
PANEL_CHECK_UNUSED_SESSIONS    ms between sweeps for unused sessions (default 2000)
PANEL_KEEP_ALIVE               ms between websocket pings (default 37000)
PANEL_PREFIX                   URL prefix when served under a sub-path (default none)
PANEL_USE_XHEADERS             trust X-Forwarded-* headers from a proxy (default false)
PANEL_LOG_LEVEL                trace, debug, info, warning, error or critical (default info)
PANEL_BASIC_AUTH               unset or empty: no login. An absolute path: a JSON file
                               mapping user names to passwords. Anything else: one
                               password, valid with any user name (refused: blank, with
                               spaces at either end, or looking like a relative file
                               name such as users.json)
PANEL_COOKIE_SECRET            required with PANEL_BASIC_AUTH, at least 32 characters;
                               signs the login cookie
PANEL_OAUTH_EXPIRY             days a login cookie stays valid (default 1, at most 3650;
                               read by Panel)
PANEL_LIVENESS_MAX_LAG         /liveness answers 503 once the server's event loop has
                               not run for this many seconds (default 300)
BOKEH_SECRET_KEY               signs the session tokens (``--session-ids signed``), so
                               that their expiry cannot be forged; at least 32
                               characters. Unset: a random key per container start

Arguments after the script name are appended to ``panel serve`` (e.g. ``--admin``),
except development flags, which are refused. ``--print-command`` as the first
argument prints the command as JSON instead of running it (secrets left out).

Why the password goes through a file: Panel 1.9 lower-cases the value of the
``PANEL_BASIC_AUTH`` environment variable when it reads it, so a mixed-case password
would never match, and ``--basic-auth PASSWORD`` would show the password in the
process list of the host. The script writes it to a private file (mode 0600) and
passes that file's path, which Panel reads at each login.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import math
import os
import re
import secrets
import shutil
import socket
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

DEPLOY_DIR = Path(__file__).resolve().parent
APP_DIR = DEPLOY_DIR.parent / "app"
SERVER = DEPLOY_DIR / "lab_serve.py"  # Panel's `panel serve` with the lab's hardened routes

DEFAULTS: dict[str, str] = {
    "PANEL_PORT": "5006",
    "PANEL_ADDRESS": "0.0.0.0",
    "PANEL_ALLOW_WEBSOCKET_ORIGIN": "localhost:5006",
    "PANEL_NUM_PROCS": "auto",
    "PANEL_MAX_PROCS": "2",
    "PANEL_NUM_THREADS": "4",
    "PANEL_SESSION_TOKEN_EXPIRATION": "300",
    "PANEL_UNUSED_SESSION_LIFETIME": "10000",
    "PANEL_CHECK_UNUSED_SESSIONS": "2000",
    "PANEL_KEEP_ALIVE": "37000",
    "PANEL_PREFIX": "",
    "PANEL_USE_XHEADERS": "false",
    "PANEL_LOG_LEVEL": "info",
    "PANEL_BASIC_AUTH": "",
    "PANEL_OAUTH_EXPIRY": "1",
    "PANEL_LIVENESS_MAX_LAG": "300",
}

# Variables this script turns into flags; they are removed from the server's
# environment because Panel or Bokeh would otherwise read them a second time
# (Panel refuses PANEL_NUM_THREADS or PANEL_BASIC_AUTH given both ways, and Bokeh's
# BOKEH_ALLOW_WS_ORIGIN silently replaces the allowed origins).
CONSUMED = (
    "PANEL_BASIC_AUTH",
    "PANEL_NUM_THREADS",
)

DEV_FLAGS = ("--dev", "--autoreload", "--show")
# Pages that show the server's log, sessions and users: only behind a login.
LOGIN_ONLY_FLAGS = ("--admin", "--admin-endpoint", "--rest-session-info")
# Largest websocket message a browser may send (Bokeh's default: 20 MB). The dashboard's
# messages are widget events of a few hundred bytes; a 20 MB one costs the event loop
# a 20 MB JSON parse, which any student could repeat.
WEBSOCKET_MAX_MESSAGE_BYTES = 1 << 20
LOG_LEVELS = ("trace", "debug", "info", "warning", "error", "critical")
MIN_COOKIE_SECRET = 32
MAX_OAUTH_EXPIRY_DAYS = 3650.0  # beyond ~2.9 million days the cookie's date overflows
_HOST = re.compile(
    r"^(?:[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\])(?::[0-9]{1,5})?$"
)
_UNITS = {"PANEL_OAUTH_EXPIRY": "days", "PANEL_LIVENESS_MAX_LAG": "seconds"}
_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off", "")
# PANEL_NUM_PROCS=auto, the default: in the seven class runs that had both, a class of 60
# on our 2-core machine got its updates during the arrivals within 0.055-0.27 s (p95)
# with two processes against 0.10-0.53 s with one (bar 0.3 s; README, "A class on a
# 2-core server"). A server with its two compute workers held 730-850 MiB once it had
# served pages, and about 3 MB more per session: a GiB each, beyond 512 MiB for nginx and
# the rest. PANEL_MAX_PROCS (default 2) keeps a big host's default at what was measured:
# more processes are more memory, and a lab server is shared with parameter studies.
PROCESS_MEMORY = 1 << 30
MEMORY_RESERVE = 512 << 20


class ConfigError(ValueError):
    """A setting that cannot be used; the message names the variable and what it accepts."""


@dataclass(frozen=True)
class Settings:
    port: int
    address: str
    origins: tuple[str, ...]
    num_procs: int | None  # None: auto
    max_procs: int  # auto's most
    num_threads: int | None
    session_token_expiration: int
    unused_session_lifetime: int
    check_unused_sessions: int
    keep_alive: int
    prefix: str
    use_xheaders: bool
    log_level: str
    basic_auth: str
    basic_auth_is_file: bool
    liveness_max_lag: float


def _get(env: Mapping[str, str], name: str) -> str:
    return env.get(name, DEFAULTS[name]).strip()


def _int(env: Mapping[str, str], name: str, lo: int, hi: int | None = None) -> int:
    raw = _get(env, name)
    try:
        value = int(raw)
    except ValueError:
        value = None
    if value is None or value < lo or (hi is not None and value > hi):
        allowed = f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
        raise ConfigError(f"{name}={raw!r}: must be {allowed}")
    return value


def _bool(env: Mapping[str, str], name: str) -> bool:
    raw = _get(env, name).lower()
    if raw in _TRUE:
        return True
    if raw in _FALSE:
        return False
    raise ConfigError(f"{name}={raw!r}: must be one of true/false, 1/0, yes/no, on/off")


def _origins(env: Mapping[str, str]) -> tuple[str, ...]:
    name = "PANEL_ALLOW_WEBSOCKET_ORIGIN"
    raw = _get(env, name)
    hosts = tuple(h.strip() for h in re.split(r"[,\s]+", raw) if h.strip())
    if not hosts:
        raise ConfigError(
            f"{name} is empty: name the host[:port] users type in their browser, "
            "e.g. lab.example.org or localhost:5006"
        )
    for host in hosts:
        if "*" in host:
            raise ConfigError(
                f"{name}={raw!r}: wildcards are refused; list every host[:port] explicitly"
            )
        if "://" in host or "/" in host:
            raise ConfigError(
                f"{name}={raw!r}: give host[:port] (e.g. lab.example.org:443), not a URL"
            )
        if not _HOST.match(host):
            raise ConfigError(f"{name}={raw!r}: {host!r} is not a host[:port]")
        if ":" in host.rsplit("]", 1)[-1]:
            port = int(host.rsplit(":", 1)[1])
            if not 1 <= port <= 65535:
                raise ConfigError(f"{name}={raw!r}: port {port} is not in [1, 65535]")
    # Browsers leave the default port out of the Origin header, and Bokeh compares a
    # port-less origin as host:80; so host:443 alone would refuse https://host.
    extra = [h[: -len(":443")] for h in hosts if h.endswith(":443")]
    return tuple(dict.fromkeys([*hosts, *extra]))


def _prefix(env: Mapping[str, str]) -> str:
    raw = _get(env, "PANEL_PREFIX")
    prefix = raw.strip("/")
    if prefix and not re.fullmatch(r"[A-Za-z0-9._~-]+(?:/[A-Za-z0-9._~-]+)*", prefix):
        raise ConfigError(
            f"PANEL_PREFIX={raw!r}: must be a URL path such as /muscle "
            "(letters, digits, '.', '_', '~', '-', separated by '/')"
        )
    return f"/{prefix}" if prefix else ""


def _password_problem(password: str) -> str | None:
    if not password.strip():
        return "is blank (only spaces): it would turn the login off"
    if password != password.strip():
        return "has spaces at its start or end (students would have to type them)"
    return None


def _basic_auth(env: Mapping[str, str]) -> tuple[str, bool]:
    name = "PANEL_BASIC_AUTH"
    value = env.get(name, "")
    if value == "":
        return "", False
    problem = _password_problem(value)
    if problem:
        raise ConfigError(f"{name}: the password {problem}; unset the variable for no login")
    secret = env.get("PANEL_COOKIE_SECRET", "") or env.get("BOKEH_COOKIE_SECRET", "")
    if len(secret) < MIN_COOKIE_SECRET:
        raise ConfigError(
            f"{name} is set, so PANEL_COOKIE_SECRET must be set too, to a random "
            f"string of at least {MIN_COOKIE_SECRET} characters (it signs the login cookie), "
            "e.g. the output of: python -c 'import secrets; print(secrets.token_urlsafe(32))'"
        )
    path = Path(value)
    if not path.is_absolute():
        if value.lower().endswith(".json") or Path(value).is_file():
            raise ConfigError(
                f"{name}={value!r} looks like a file name: give the file's absolute path "
                "(e.g. /run/secrets/users.json), or a password that is not a file name"
            )
        return value, False
    if not path.is_file():
        raise ConfigError(f"{name}={value!r}: no such file")
    try:
        users = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"{name}={value!r}: cannot read it as JSON: {err}") from err
    ok = (
        isinstance(users, dict)
        and users
        and all(isinstance(k, str) and isinstance(v, str) and k and v for k, v in users.items())
    )
    if not ok:
        raise ConfigError(
            f"{name}={value!r}: the file must hold a JSON object mapping "
            'user names to passwords, e.g. {"alice": "...", "bob": "..."}'
        )
    for user, password in users.items():
        problem = _password_problem(password)
        if problem:
            raise ConfigError(f"{name}={value!r}: the password of user {user!r} {problem}")
    return str(path), True


def _address(env: Mapping[str, str]) -> str:
    name = "PANEL_ADDRESS"
    raw = _get(env, name) or "0.0.0.0"
    try:
        socket.getaddrinfo(raw, None, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as err:
        raise ConfigError(
            f"{name}={raw!r}: not an address of this machine or a host name it can resolve "
            f"({err}); e.g. 0.0.0.0 (every interface), 127.0.0.1 or ::"
        ) from err
    return raw


def check_can_listen(settings: Settings) -> None:
    """Bind the address and port once, as the server will, so that a refusal names them."""
    try:
        infos = socket.getaddrinfo(
            settings.address, settings.port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )
    except socket.gaierror as err:
        raise ConfigError(f"PANEL_ADDRESS={settings.address!r}: {err}") from err
    for family, kind, proto, _, sockaddr in infos:
        with socket.socket(family, kind, proto) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as Tornado does
            try:
                sock.bind(sockaddr)
            except OSError as err:
                if err.errno == errno.EADDRINUSE:
                    raise ConfigError(
                        f"PANEL_PORT={settings.port}: the port is in use on "
                        f"PANEL_ADDRESS={settings.address!r}"
                    ) from err
                raise ConfigError(
                    f"PANEL_ADDRESS={settings.address!r}: cannot listen there ({err.strerror}); "
                    "use an address of this machine, e.g. 0.0.0.0 or 127.0.0.1"
                ) from err


def _num_procs(env: Mapping[str, str]) -> int | None:
    if _get(env, "PANEL_NUM_PROCS").lower() == "auto":
        return None
    try:
        return _int(env, "PANEL_NUM_PROCS", 0, 64)
    except ConfigError as err:
        raise ConfigError(f"{err}, or auto") from None


def _positive_float(env: Mapping[str, str], name: str, hi: float) -> float:
    raw = _get(env, name)
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not (0 < value <= hi):  # also refuses nan and inf
        raise ConfigError(f"{name}={raw!r}: must be a number of {_UNITS[name]} in (0, {hi:g}]")
    return value


def parse_settings(env: Mapping[str, str]) -> Settings:
    """Read and check every setting; raise ConfigError on the first bad one."""
    if env.get("BOKEH_ALLOW_WS_ORIGIN"):
        raise ConfigError(
            "BOKEH_ALLOW_WS_ORIGIN is set; it would override the checked origin list. "
            "Unset it and use PANEL_ALLOW_WEBSOCKET_ORIGIN"
        )
    threads_raw = _get(env, "PANEL_NUM_THREADS")
    num_threads = None if threads_raw == "" else _int(env, "PANEL_NUM_THREADS", 0, 64)
    log_level = _get(env, "PANEL_LOG_LEVEL").lower()
    if log_level not in LOG_LEVELS:
        raise ConfigError(f"PANEL_LOG_LEVEL={log_level!r}: must be one of {', '.join(LOG_LEVELS)}")
    _positive_float(env, "PANEL_OAUTH_EXPIRY", MAX_OAUTH_EXPIRY_DAYS)
    max_lag = _positive_float(env, "PANEL_LIVENESS_MAX_LAG", 86400.0)
    key = env.get("BOKEH_SECRET_KEY", "")
    if key and len(key) < MIN_COOKIE_SECRET:
        raise ConfigError(
            f"BOKEH_SECRET_KEY must be at least {MIN_COOKIE_SECRET} characters (or unset, "
            "for a random key per start)"
        )
    auth, auth_is_file = _basic_auth(env)
    return Settings(
        port=_int(env, "PANEL_PORT", 1, 65535),
        address=_address(env),
        origins=_origins(env),
        num_procs=_num_procs(env),
        max_procs=_int(env, "PANEL_MAX_PROCS", 1, 64),
        num_threads=num_threads,
        session_token_expiration=_int(env, "PANEL_SESSION_TOKEN_EXPIRATION", 1),
        unused_session_lifetime=_int(env, "PANEL_UNUSED_SESSION_LIFETIME", 1000),
        check_unused_sessions=_int(env, "PANEL_CHECK_UNUSED_SESSIONS", 100),
        keep_alive=_int(env, "PANEL_KEEP_ALIVE", 0),
        prefix=_prefix(env),
        use_xheaders=_bool(env, "PANEL_USE_XHEADERS"),
        log_level=log_level,
        basic_auth=auth,
        basic_auth_is_file=auth_is_file,
        liveness_max_lag=max_lag,
    )


def check_extra_args(extra: Sequence[str], login: bool = True) -> list[str]:
    """Arguments appended to ``panel serve``: no development flags, no wildcard origin,
    no admin pages without a login."""
    out = list(extra)
    for i, arg in enumerate(out):
        flag = arg.split("=", 1)[0]
        if flag in DEV_FLAGS:
            raise ConfigError(f"{flag} is a development flag and is not allowed in the lab image")
        if flag == "--num-procs":
            raise ConfigError(
                "--num-procs: set PANEL_NUM_PROCS instead (Panel's own worker processes "
                "split a page from its websocket)"
            )
        if flag in LOGIN_ONLY_FLAGS and not login:
            raise ConfigError(
                f"{flag} shows the server's log, sessions and users to whoever reaches the "
                "port: set PANEL_BASIC_AUTH (a login) to use it"
            )
        if flag == "--allow-websocket-origin":
            value = arg.split("=", 1)[1] if "=" in arg else (out[i + 1] if i + 1 < len(out) else "")
            if "*" in value:
                raise ConfigError("--allow-websocket-origin with a wildcard is refused")
    return out


def build_command(
    settings: Settings, extra: Sequence[str] = (), auth_file: str | None = None
) -> list[str]:
    """The ``panel serve`` command line; ``auth_file`` is the credentials file, if any."""
    cmd = [
        sys.executable, str(SERVER), "serve", str(APP_DIR),
        "--address", settings.address,
        "--port", str(settings.port),
        "--liveness",
        "--liveness-max-lag", f"{settings.liveness_max_lag:g}",
        "--num-procs", "1",  # several processes: lab_supervisor.py, never Panel's fork
        "--session-token-expiration", str(settings.session_token_expiration),
        "--unused-session-lifetime", str(settings.unused_session_lifetime),
        "--check-unused-sessions", str(settings.check_unused_sessions),
        "--keep-alive", str(settings.keep_alive),
        "--session-ids", "signed",
        "--websocket-max-message-size", str(WEBSOCKET_MAX_MESSAGE_BYTES),
        "--log-level", settings.log_level,
    ]  # fmt: skip
    for host in settings.origins:
        cmd += ["--allow-websocket-origin", host]
    if settings.num_threads is not None:
        cmd += ["--num-threads", str(settings.num_threads)]
    if settings.prefix:
        cmd += ["--prefix", settings.prefix]
    if settings.use_xheaders:
        cmd.append("--use-xheaders")
    if settings.basic_auth:
        if auth_file is None:
            raise ConfigError("internal: basic authentication needs a credentials file")
        cmd += ["--basic-auth", auth_file]
    cmd += check_extra_args(extra, login=bool(settings.basic_auth))
    return cmd


def child_environment(env: Mapping[str, str]) -> dict[str, str]:
    """The server's environment: the caller's, minus the variables turned into flags."""
    child = {k: v for k, v in env.items() if k not in CONSUMED}
    child.setdefault("PANEL_OAUTH_EXPIRY", DEFAULTS["PANEL_OAUTH_EXPIRY"])
    if not child.get("BOKEH_SECRET_KEY"):
        # Generated before the exec, so every worker of --num-procs shares it.
        child["BOKEH_SECRET_KEY"] = secrets.token_urlsafe(32)
    return child


def write_password_file(password: str) -> str:
    """Write one password (valid for any user name) where only this user can read it."""
    directory = tempfile.mkdtemp(prefix="muscle-core-auth-")
    path = os.path.join(directory, "basic-auth.json")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        # A JSON string (not an object): Panel accepts it for every user name.
        json.dump(password, fh)
    return path


def main(argv: Sequence[str] | None = None, env: Mapping[str, str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    env = dict(os.environ if env is None else env)
    print_only = bool(args) and args[0] == "--print-command"
    if print_only:
        args = args[1:]
    try:
        settings = parse_settings(env)
        if not (APP_DIR / "main.py").is_file():
            raise ConfigError(f"no dashboard at {APP_DIR / 'main.py'}")
        processes, why = process_count(settings)
        nginx = find_nginx() if processes > 1 else None
        if processes > 1 and nginx is None:
            refusal = (
                f"PANEL_NUM_PROCS={settings.num_procs} starts {processes} servers behind "
                "nginx, and nginx is not installed (apt-get install nginx)"
            )
            if settings.num_procs is None:
                processes, why = 1, f"{why}; nginx is not installed, so one process"
            elif not print_only:
                raise ConfigError(refusal)
            else:  # printed all the same, with what running it here would say
                print(f"muscle-core lab server: {refusal} (run here: refused)", file=sys.stderr)
        if print_only:
            auth_file = "<credentials file>" if settings.basic_auth else None
            if processes == 1:
                print(json.dumps({"argv": build_command(settings, args, auth_file)}, indent=1))
            else:
                one = build_command(backend_settings(settings, 0), args, auth_file)
                one[one.index("--port") + 1] = "<a free loopback port>"
                nginx = {"listen": f"{settings.address}:{settings.port}", "config": "nginx.conf"}
                print(json.dumps({"servers": [one] * processes, "nginx": nginx}, indent=1))
            return 0
        check_can_listen(settings)
        auth_file = None
        if settings.basic_auth:
            auth_file = (
                settings.basic_auth
                if settings.basic_auth_is_file
                else write_password_file(settings.basic_auth)
            )
        cmd = build_command(settings, args, auth_file)
    except ConfigError as err:
        print(f"muscle-core lab server: {err}", file=sys.stderr)
        return 2
    if why:
        print(f"muscle-core lab server: {why}")
    sys.stdout.flush()
    if processes > 1:
        assert nginx is not None
        return _supervised(settings, args, auth_file, env, processes, nginx)
    os.execve(cmd[0], cmd, child_environment(env))
    return 0  # not reached: execve replaces this process


CGROUP_V1_CPU = "/sys/fs/cgroup/cpu"
CGROUP_V1_MEMORY = "/sys/fs/cgroup/memory/memory.limit_in_bytes"


def _read(path: str) -> str | None:
    try:
        with open(path, encoding="ascii") as fh:
            return fh.read().strip()
    except OSError:
        return None


def usable_cores(cpu_max: str = "/sys/fs/cgroup/cpu.max", cpu_v1: str = CGROUP_V1_CPU) -> int:
    """The cores this process may use: its CPU affinity (``docker run --cpuset-cpus``),
    capped by its cgroup's CPU quota rounded up (``--cpus``: cgroup v2 ``cpu.max``, or
    v1 ``cpu.cfs_quota_us`` / ``cpu.cfs_period_us``); at least 1. ``os.cpu_count()``
    counts the host's, whatever the container may use."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    quota: str | None
    v2 = _read(cpu_max)
    if v2 is not None:
        quota, period = [*v2.split(), "", ""][:2]
    else:
        quota = _read(os.path.join(cpu_v1, "cpu.cfs_quota_us"))
        period = _read(os.path.join(cpu_v1, "cpu.cfs_period_us")) or ""
    try:
        if quota not in (None, "max", "-1"):
            cores = min(cores, math.ceil(int(quota) / int(period)))  # type: ignore[arg-type]
    except (ValueError, ZeroDivisionError):
        pass  # not a quota
    return max(1, cores)


def usable_memory(
    memory_max: str = "/sys/fs/cgroup/memory.max",
    meminfo: str = "/proc/meminfo",
    memory_v1: str = CGROUP_V1_MEMORY,
) -> int | None:
    """Bytes this process may still use: the kernel's MemAvailable (a snapshot of the
    host's), capped by its cgroup's limit (``docker run --memory``: cgroup v2
    ``memory.max``, or v1 ``memory.limit_in_bytes``, where 2^62 and more means none);
    None where neither is known."""
    found: list[int] = []
    for line in (_read(meminfo) or "").splitlines():
        if line.startswith("MemAvailable:"):
            with contextlib.suppress(ValueError, IndexError):
                found.append(int(line.split()[1]) * 1024)  # kB
    limit = _read(memory_max)
    if limit is None:
        limit = _read(memory_v1)
    with contextlib.suppress(TypeError, ValueError):
        if limit != "max" and int(limit) < 1 << 62:  # type: ignore[arg-type]
            found.append(int(limit))  # type: ignore[arg-type]
    return min(found) if found else None


def process_count(
    settings: Settings,
    cpu_max: str = "/sys/fs/cgroup/cpu.max",
    memory_max: str = "/sys/fs/cgroup/memory.max",
    meminfo: str = "/proc/meminfo",
    cgroup_v1: tuple[str, str] = (CGROUP_V1_CPU, CGROUP_V1_MEMORY),
) -> tuple[int, str]:
    """How many server processes to start, and why (empty for an explicit number)."""
    if settings.num_procs:
        return settings.num_procs, ""
    cores = usable_cores(cpu_max, cgroup_v1[0])
    if settings.num_procs == 0:
        return cores, f"PANEL_NUM_PROCS=0: {cores} usable core(s), {cores} process(es)"
    memory = usable_memory(memory_max, meminfo, cgroup_v1[1])
    n = min(cores, settings.max_procs)
    if memory is not None:
        n = min(n, (memory - MEMORY_RESERVE) // PROCESS_MEMORY)
    n = max(1, n)
    mem = "unknown memory" if memory is None else f"{memory / (1 << 30):.1f} GiB of memory"
    return n, (
        f"PANEL_NUM_PROCS=auto: {cores} usable core(s), {mem}, {n} process(es) "
        "(one per core, at most one per GiB beyond 512 MiB and "
        f"PANEL_MAX_PROCS={settings.max_procs})"
    )


def backend_settings(settings: Settings, port: int) -> Settings:
    """One of several servers behind the container's nginx: loopback, one process."""
    return dataclasses.replace(
        settings, port=port, address="127.0.0.1", num_procs=1, use_xheaders=True
    )


def find_nginx() -> str | None:
    return shutil.which("nginx") or shutil.which("nginx", path="/usr/sbin:/usr/local/sbin")


def _supervised(
    settings: Settings,
    args: Sequence[str],
    auth_file: str | None,
    env: Mapping[str, str],
    n: int,
    nginx: str,
) -> int:
    import lab_supervisor  # beside this file; standard library only

    ports = lab_supervisor.free_loopback_ports(n)
    servers = [build_command(backend_settings(settings, p), args, auth_file) for p in ports]
    return lab_supervisor.supervise(
        servers,
        child_environment(env),
        nginx,
        settings.address,
        settings.port,
        ports,
        forwarded=settings.use_xheaders,
    )


if __name__ == "__main__":
    sys.exit(main())
