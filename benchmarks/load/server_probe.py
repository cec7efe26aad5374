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


# Opt-in (MUSCLE_LOAD_PROBE_MALLOC=1): every 2 s, glibc's own account of the heap
# (mallinfo2: bytes in use, free bytes kept in the arenas, mmapped bytes, arenas) and
# the process's thread count, to tell live Python objects from allocator high-water.
# MUSCLE_LOAD_PROBE_TRIM=1 additionally calls malloc_trim(0) after each count and
# records what that returned to the system. Diagnosis only: the image sets neither.
def _malloc_stats() -> None:
    import ctypes
    import gc
    import sys
    import threading

    class _MallInfo2(ctypes.Structure):
        _fields_ = [
            (name, ctypes.c_size_t)
            for name in (
                "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                "fsmblks", "uordblks", "fordblks", "keepcost",
            )
        ]  # fmt: skip

    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = _MallInfo2
    info = libc.mallinfo2()
    rec = {
        "malloc": {
            "arena_mb": info.arena / 2**20,  # bytes taken from the system by brk/arenas
            "mmap_mb": info.hblkhd / 2**20,
            "in_use_mb": info.uordblks / 2**20,
            "free_in_arenas_mb": info.fordblks / 2**20,
            "threads": threading.active_count(),
            "modules": len(sys.modules),  # lazily imported modules grow RSS once
            "gc_objects": len(gc.get_objects()),
        },
        "time": time.time(),
    }
    if os.environ.get("MUSCLE_LOAD_PROBE_TRIM") == "1":
        import psutil

        before = psutil.Process().memory_info().rss
        libc.malloc_trim(0)
        rec["malloc"]["trim_released_mb"] = (before - psutil.Process().memory_info().rss) / 2**20
    with open(_PATH, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(rec) + "\n")


if os.environ.get("MUSCLE_LOAD_PROBE_MALLOC") == "1":
    import panel as pn

    pn.state.schedule_task("muscle-load-probe-malloc", _malloc_stats, period="2s")


# Opt-in (MUSCLE_LOAD_PROBE_TRACEMALLOC=1): trace Python allocations and, every 20 s,
# write the 25 source lines holding the most memory, to see what a growth is made of.
# Slows the server several-fold: diagnosis only.
def _tracemalloc_top() -> None:
    import tracemalloc

    snap = tracemalloc.take_snapshot().filter_traces(
        [tracemalloc.Filter(False, tracemalloc.__file__)]
    )
    top = snap.statistics("lineno")[:25]
    rec = {
        "tracemalloc": {
            "traced_mb": tracemalloc.get_traced_memory()[0] / 2**20,
            "top": [[str(s.traceback[0]), round(s.size / 2**20, 3), s.count] for s in top],
        },
        "time": time.time(),
    }
    with open(_PATH, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(rec) + "\n")


if os.environ.get("MUSCLE_LOAD_PROBE_TRACEMALLOC") == "1":
    import tracemalloc

    import panel as pn

    tracemalloc.start(1)
    pn.state.schedule_task("muscle-load-probe-tracemalloc", _tracemalloc_top, period="20s")
