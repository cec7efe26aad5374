"""Several single-process lab servers behind nginx in one container (``PANEL_NUM_PROCS`` > 1).

Panel's ``--num-procs`` forks workers that share one listening socket, so a page's
GET and its websocket land on different processes about half the time and the page
is built twice (issue 8: more processes made a class slower). Here every process is
an ordinary single-process lab server on its own loopback port, and nginx, listening
on ``PANEL_PORT``, keeps each browser on one of them with the documented
configuration ``deploy/nginx/muscle-core.conf`` (stickiness by a route cookie).

The entry point runs :func:`supervise` as the container's PID 1: it starts the
servers and nginx, passes SIGTERM and SIGINT on to all of them, reaps every child,
and stops everything (exit status 1) as soon as one of them ends on its own, so that
the orchestrator restarts the container instead of leaving it half-working. Each
child also gets SIGTERM from the kernel if the supervisor itself dies
(``PR_SET_PDEATHSIG``, Linux).

Standard library only (it runs before, and beside, the servers).
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import re
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

STICKY_CONF = Path(__file__).resolve().parent / "nginx" / "muscle-core.conf"
STOP_SECONDS = 9.0


def backends_file(port: int) -> Path:
    """Where the servers' loopback ports are written for deploy/healthcheck.py, which
    checks each of them (nginx's route would show it one of them at a time), with the
    supervisor's pid: a file left by a killed supervisor names a dead one."""
    return Path(tempfile.gettempdir()) / f"muscle-core-backends-{port}.json"


def listed_backends(port: int) -> list[int]:
    """The loopback ports of a running supervisor on ``port``, else [] (one process)."""
    try:
        listed = json.loads(backends_file(port).read_text(encoding="utf-8"))
        os.kill(int(listed["pid"]), 0)  # alive (signal 0 only checks)
        return [int(p) for p in listed["ports"]]
    except (OSError, ValueError, KeyError, TypeError):
        return []


class _Stop(Exception):
    """Raised by the SIGTERM/SIGINT handler to end the supervisor's wait."""


def free_loopback_ports(n: int) -> list[int]:
    """``n`` ports free on 127.0.0.1 now (held together, so they differ)."""
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _listen(address: str, port: int) -> str:
    return f"[{address}]:{port}" if ":" in address else f"{address}:{port}"


#: nginx's open files and connections: a websocket holds two connections, so nginx's
#: default 1024 would be about 500 tabs, and an outsider's idle sockets would take the rest
NGINX_FILES, NGINX_CONNECTIONS = 40_000, 16_384


def open_files() -> tuple[int, int]:
    """(worker_rlimit_nofile, worker_connections): NGINX_FILES and NGINX_CONNECTIONS, at
    most this process's hard limit on open files, which nginx may not raise (outside
    Docker here: 20000, and nginx logged "setrlimit(RLIMIT_NOFILE, 40000) failed")."""
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    files = NGINX_FILES if hard == resource.RLIM_INFINITY else min(NGINX_FILES, hard)
    return files, min(NGINX_CONNECTIONS, files)


def nginx_config(
    address: str, port: int, backends: Sequence[int], workdir: str, forwarded: bool
) -> str:
    """nginx.conf: the documented sticky server block, with our ports and private paths.

    ``forwarded``: a proxy in front of the container sets X-Forwarded-For
    (``PANEL_USE_XHEADERS=true``); nginx then takes the client address from it.
    """
    site = STICKY_CONF.read_text(encoding="utf-8")
    servers = "".join(f"    server 127.0.0.1:{p};\n" for p in backends)
    site, n = re.subn(
        r"(?m)^    server 127\.0\.0\.1:\d+;\n(?:    server 127\.0\.0\.1:\d+;\n)*", servers, site
    )
    site, m = re.subn(r"(?m)^    listen 80;$", f"    listen {_listen(address, port)};", site)
    if n != 1 or m != 1:
        raise RuntimeError(f"{STICKY_CONF}: no upstream server lines or listen line to replace")
    real_ip = (
        "    real_ip_header X-Forwarded-For;\n"
        "    set_real_ip_from 0.0.0.0/0;\n"
        "    set_real_ip_from ::/0;\n"
        # the scheme the outer proxy saw (https), not this hop's http
        "    map $http_x_forwarded_proto $muscle_scheme {\n"
        "        https https;\n"
        "        http http;\n"
        "        default $scheme;\n"
        "    }\n"
        if forwarded
        else ""
    )
    if forwarded:
        site, k = re.subn(r"(X-(?:Forwarded-Proto|Scheme)) \$scheme;", r"\1 $muscle_scheme;", site)
        if k != 2:
            raise RuntimeError(f"{STICKY_CONF}: no X-Forwarded-Proto and X-Scheme lines")
    temp = "".join(
        f"    {kind}_temp_path {workdir}/{kind};\n"
        for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi")
    )
    files, connections = open_files()
    return (
        "daemon off;\n"
        "worker_processes 1;\n"
        f"worker_rlimit_nofile {files};\n"
        f"pid {workdir}/nginx.pid;\n"
        "error_log stderr warn;\n"
        f"events {{ worker_connections {connections}; }}\n"
        "http {\n"
        "    access_log off;\n"
        "    server_tokens off;\n"
        f"{temp}{real_ip}"
        "    client_body_buffer_size 1m;\n"
        "    proxy_max_temp_file_size 0;\n"
        f"{site}\n"
        "}\n"
    )


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the supervisor dies (Linux)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def supervise(
    servers: Sequence[Sequence[str]],
    env: Mapping[str, str],
    nginx: str,
    address: str,
    port: int,
    backends: Sequence[int],
    forwarded: bool,
) -> int:
    """Run the servers and nginx until a signal (exit 0) or until one of them ends (1)."""
    workdir = tempfile.mkdtemp(prefix="muscle-core-nginx-")
    conf = Path(workdir) / "nginx.conf"
    conf.write_text(nginx_config(address, port, backends, workdir, forwarded), encoding="utf-8")
    children: dict[int, str] = {}

    def on_signal(signum: int, frame: object) -> None:
        raise _Stop

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    ended = None
    try:
        for i, argv in enumerate(servers):
            proc = subprocess.Popen(list(argv), env=dict(env), preexec_fn=_die_with_parent)
            children[proc.pid] = f"server {i + 1} (127.0.0.1:{backends[i]})"
        ended = _wait_listening(backends, children)  # so that nginx's first requests find them
        listed = backends_file(port)
        listed.write_text(json.dumps({"pid": os.getpid(), "ports": list(backends)}), "utf-8")
        if ended is None:
            proc = subprocess.Popen(
                [nginx, "-e", "stderr", "-p", workdir, "-c", str(conf)],
                env=dict(env),
                preexec_fn=_die_with_parent,
            )
            children[proc.pid] = "nginx"
            # the servers' own "app running at" lines name their loopback ports
            print(
                f"muscle-core lab server: nginx listens on {address}:{port} for the "
                f"{len(servers)} servers (127.0.0.1:{', '.join(map(str, backends))}); "
                "students open /app there",
                file=sys.stderr,
                flush=True,
            )
        while ended is None:
            pid, code = os.waitpid(-1, 0)  # any child, our servers' orphans included
            name = children.pop(pid, None)
            if name is not None:
                ended = (name, os.waitstatus_to_exitcode(code))
    except (_Stop, ChildProcessError):
        pass
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    status = 0
    if ended is not None:
        print(
            f"muscle-core lab server: {ended[0]} ended (status {ended[1]}); stopping the others",
            file=sys.stderr,
            flush=True,
        )
        status = 1
    _stop(children)
    shutil.rmtree(workdir, ignore_errors=True)
    backends_file(port).unlink(missing_ok=True)
    return status


def _wait_listening(
    ports: Sequence[int], children: dict[int, str], timeout: float = 120
) -> tuple[str, int] | None:
    """Until every server accepts connections or ``timeout``; (name, status) of a child
    that ended meanwhile (reaped and removed from ``children``), else None."""
    deadline = time.monotonic() + timeout
    waiting = list(ports)
    while waiting and time.monotonic() < deadline:
        for pid in list(children):
            done, code = os.waitpid(pid, os.WNOHANG)
            if done:
                return children.pop(pid), os.waitstatus_to_exitcode(code)
        try:
            socket.create_connection(("127.0.0.1", waiting[0]), timeout=1).close()
            waiting.pop(0)
        except OSError:
            time.sleep(0.1)
    return None


def _stop(children: dict[int, str]) -> None:
    for pid in children:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + STOP_SECONDS
    while children and time.monotonic() < deadline:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            time.sleep(0.05)
        else:
            children.pop(pid, None)
    for pid in children:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(ChildProcessError):
        while os.waitpid(-1, os.WNOHANG)[0]:
            pass
