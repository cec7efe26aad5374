"""Run every solver benchmark (``make bench``) and sum up the bars of issue 2, item 11.

In order, each in its own process, each printing its table and writing
``benchmarks/results/<name>.json``: spectrum.py, profile_default.py,
default_run.py (bar (ii) in batches against the load), solvers.py, large.py, and
the sweep (sweep_bench.py) and dashboard-update (app_update.py) benchmarks. The
full run took 16 minutes on 2 cores (load 0.1-1.2), most of it the capped naive peer
(N = 100 and 1000) and N = 10^5; ``--quick`` leaves out N = 1000 and N = 10^5, caps
the peer at 60 s and runs two batches of bar (ii).

    python benchmarks/run_all.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import _common

_common.limit_blas_threads()


def summarise() -> None:
    """The bars, from the JSON files the scripts wrote."""
    print("\n======== bars (issue 2, item 11)")
    try:
        solvers = json.loads((_common.RESULTS / "solvers.json").read_text())
        for b in solvers["bars"]:
            print(f"[{'PASS' if b['passes'] else 'FAIL'}] {b['bar']}: {b['measured']}")
        d = json.loads((_common.RESULTS / "solver_default.json").read_text())
        q, pool = d["quietest_batch"], d["pooled"]
        print(
            f"[{'PASS' if pool['passes'] else 'FAIL'}] (ii) again, {len(d['batches'])} batches "
            f"of 30 over time: pooled median {_common.seconds(pool['median'])}; per batch "
            f"{', '.join(_common.seconds(b['median']) for b in d['batches'])}; at the lowest "
            f"load ({q['load_1min']:.2f}) {_common.seconds(q['median'])}"
        )
        spec = json.loads((_common.RESULTS / "spectrum.json").read_text())["timing"]
        print(
            f"[{'PASS' if spec['passes'] else 'FAIL'}] (iii) both spectra at "
            f"N={spec['segments']} <= 0.2 s: {_common.seconds(spec['both']['median'])}"
        )
    except (OSError, KeyError, ValueError) as exc:
        print(f"could not read the results: {exc}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="skip N=1000 and N=1e5; cap 60 s")
    a = p.parse_args(argv)
    jobs = [
        ["spectrum.py"],
        ["profile_default.py"],
        ["default_run.py", *(["--batches", "2"] if a.quick else [])],
        ["solvers.py", *(["--skip-1000", "--cap", "60"] if a.quick else [])],
        ["large.py", *(["--segments", "10000"] if a.quick else [])],
        ["sweep_bench.py"],
        ["app_update.py"],
    ]
    failed = []
    for job in jobs:
        print(f"\n######## {' '.join(job)}  (load {_common.load_average()})", flush=True)
        start = time.perf_counter()
        rc = subprocess.call([sys.executable, str(_common.HERE / job[0]), *job[1:]])
        print(f"######## {job[0]}: exit {rc} after {time.perf_counter() - start:.0f} s")
        if rc:
            failed.append(job[0])

    summarise()
    print(f"load average now: {_common.load_average()}")
    if failed:
        print(f"scripts that failed: {', '.join(failed)}")
    # a bar that fails is a finding, not a crash: the exit status only reports crashes
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
