"""Docker HEALTHCHECK of the lab image: exit 0 when the server answers on /liveness.

Reads the same PANEL_PORT and PANEL_PREFIX as the entry point, so the check follows
the server wherever it is configured to listen. With several processes behind nginx
(PANEL_NUM_PROCS > 1) it asks each of them too, on the loopback ports the supervisor
lists (lab_supervisor.backends_file): nginx routes one request to one of them, so a
stuck process would be seen only when a check happened to land on it. Standard
library only (the slim image has no curl).
"""

from __future__ import annotations

import json
import os
import sys
import urllib.error
import urllib.request

from lab_supervisor import listed_backends  # beside this file; standard library only


def liveness_url(env: dict[str, str] | os._Environ[str]) -> str:
    port = env.get("PANEL_PORT", "5006").strip() or "5006"
    prefix = env.get("PANEL_PREFIX", "").strip().strip("/")
    prefix = f"/{prefix}" if prefix else ""
    return f"http://127.0.0.1:{port}{prefix}/liveness"


def backend_urls(env: dict[str, str] | os._Environ[str], public: str) -> list[str]:
    """/liveness of every server behind the container's nginx, if the supervisor runs
    (one process: none, the public port is the server)."""
    port = env.get("PANEL_PORT", "5006").strip() or "5006"
    if not port.isdigit():
        return []
    path = public.split(f":{port}", 1)[1]
    return [f"http://127.0.0.1:{p}{path}" for p in listed_backends(int(port))]


def check(url: str) -> str | None:
    """None if ``url`` answers that every check passed, else why not."""
    try:
        with urllib.request.urlopen(url, timeout=4.0) as r:
            body = json.loads(r.read().decode("utf-8"))
    except (OSError, ValueError, urllib.error.URLError) as err:
        return f"{url}: {err}"
    if not (isinstance(body, dict) and body and all(v is True for v in body.values())):
        return f"{url} answered {body!r}"
    return None


def main() -> int:
    url = liveness_url(os.environ)
    for each in [*backend_urls(os.environ, url), url]:  # each server, then nginx's port
        why = check(each)
        if why is not None:
            print(f"unhealthy: {why}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
