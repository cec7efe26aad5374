"""Compile the solver's numba kernels into ``NUMBA_CACHE_DIR``, for the image.

Run when the image is built (Dockerfile). Without it each new container compiled the
kernels and the compiled Rodas3 at its first run: 24 compilations; this script's whole
process took 17.0-17.6 s, against 1.5 s from the cache (two cold processes, one warm, outside
Docker, with the overdamped balance and the growth fit's kernel; 11.3-11.8 s before). The
runs are the dashboard's (``method="auto"``: the compiled Rodas3 at N = 17, CVODE with
the compiled right-hand side at N = 200), with and without base material.

numba keys its cache by the source files and by the CPU: on a machine whose CPU differs
from the build machine's, the kernels are compiled again at the first run and written to
the same directory (it stays writable by the server's user).

Prints one JSON line: the cache directory, the compilations and the runs' verdicts. Exits
1 if a run fails, or 2 if numba has no cache directory to write (NUMBA_CACHE_DIR unset).
"""

from __future__ import annotations

import json
import os
import sys


def main() -> int:
    cache = os.environ.get("NUMBA_CACHE_DIR")
    if not cache:
        print("NUMBA_CACHE_DIR is not set: nothing to warm", file=sys.stderr)
        return 2
    from numba.core import event

    from muscle_core import kernels
    from muscle_core.chain import Chain
    from muscle_core.muscle import Muscle
    from muscle_core.results import simulate

    runs = []
    with event.install_recorder("numba:compile") as recorder:
        kernels.warm(balance=True)  # what a compute worker process does first
        for chi_bm in (0.0, 0.001):
            for segments in (17, 200):
                result = simulate(
                    Chain(muscle=Muscle(chi_bm=chi_bm), segments=segments), method="auto"
                )
                runs.append({"chi_bm": chi_bm, "segments": segments, "ok": result.success})
    compiled = sum(1 for _, e in recorder.buffer if e.is_start)
    print(json.dumps({"cache": cache, "compiled": compiled, "runs": runs}))
    return 0 if all(r["ok"] for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
