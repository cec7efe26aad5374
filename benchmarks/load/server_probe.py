"""``panel serve --setup`` hook for the load benchmarks: record Bokeh's session counts.

Bokeh's server has a stats job (``--stats-log-frequency``) that counts, per app,
its sessions and how many of them have no connection; it logs them at DEBUG level.
This hook turns that logger up, keeps its lines off the console and appends each
count as one JSON line to the file named by ``MUSCLE_LOAD_PROBE_FILE``. The counts
are the server's own bookkeeping, the same objects its cleanup job destroys.
Not used by the lab image itself.
"""

import json
import logging
import os
import time

_PATH = os.environ["MUSCLE_LOAD_PROBE_FILE"]
_SESSIONS = "[pid %d]   %s has %d sessions with %d unused"
_CLIENTS = "[pid %d] %d clients connected"


class _ProbeHandler(logging.Handler):
    def emit(self, record: logging.LogRecord) -> None:
        if record.msg == _SESSIONS:
            pid, app, sessions, unused = record.args
            rec = {"pid": pid, "app": app, "sessions": sessions, "unused": unused}
        elif record.msg == _CLIENTS:
            pid, clients = record.args
            rec = {"pid": pid, "clients": clients}
        else:
            return
        rec["time"] = time.time()
        with open(_PATH, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(rec) + "\n")


class _OnlyInfoAndUp(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.INFO


_logger = logging.getLogger("bokeh.server.tornado")
_logger.setLevel(logging.DEBUG)
_logger.addHandler(_ProbeHandler())
# The DEBUG level set above must not flood the console through the parent handlers.
for _handler in logging.getLogger("bokeh").handlers + logging.getLogger().handlers:
    _handler.addFilter(_OnlyInfoAndUp())


# Opt-in (MUSCLE_LOAD_PROBE_OBJECTS=1): every 10 s, count the live objects of the
# classes that make up a session, to tell retained sessions from allocator high-water.
# gc.get_objects() walks the whole heap, so this is for diagnosis, not for timings.
_OBJECT_TYPES = ("Document", "ServerSession", "Dashboard", "Figure", "ColumnDataSource")


def _count_objects() -> None:
    import gc
    from collections import Counter

    gc.collect()
    counts = Counter(type(o).__name__ for o in gc.get_objects())
    rec = {"objects": {name: counts.get(name, 0) for name in _OBJECT_TYPES}, "time": time.time()}
    with open(_PATH, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(rec) + "\n")


if os.environ.get("MUSCLE_LOAD_PROBE_OBJECTS") == "1":
    import panel as pn

    pn.state.schedule_task("muscle-load-probe-objects", _count_objects, period="10s")
