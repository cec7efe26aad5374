"""Docker HEALTHCHECK of the lab image: exit 0 when the server answers on /liveness.

Reads the same PANEL_PORT and PANEL_PREFIX as the entry point, so the check follows
the server wherever it is configured to listen. Standard library only (the slim
image has no curl).
"""

from __future__ import annotations

import json
import os
import sys
import urllib.error
import urllib.request


def liveness_url(env: dict[str, str] | os._Environ[str]) -> str:
    port = env.get("PANEL_PORT", "5006").strip() or "5006"
    prefix = env.get("PANEL_PREFIX", "").strip().strip("/")
    prefix = f"/{prefix}" if prefix else ""
    return f"http://127.0.0.1:{port}{prefix}/liveness"


def main() -> int:
    url = liveness_url(os.environ)
    try:
        with urllib.request.urlopen(url, timeout=4.0) as r:
            body = json.loads(r.read().decode("utf-8"))
    except (OSError, ValueError, urllib.error.URLError) as err:
        print(f"unhealthy: {url}: {err}", file=sys.stderr)
        return 1
    if not (isinstance(body, dict) and body and all(v is True for v in body.values())):
        print(f"unhealthy: {url} answered {body!r}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
