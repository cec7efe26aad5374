"""The overdamped chain far from the paper's muscle: ``method="auto"`` (RK45, or BDF with
the exact Jacobian where a stiff base material needs it) against plain RK45, the method
it had before, in the same run.

Each setting runs once per method with the same wall-time budget; the table gives the
time to t_end = 6 s, or how far the run got within the budget, and where both reached
t_end the largest stretch difference between them.

    python benchmarks/overdamped_stiff.py                 # N = 17, 20 s budget
    python benchmarks/overdamped_stiff.py --budget 5      # a quicker look
"""

from __future__ import annotations

import argparse
import time

from _common import limit_blas_threads, load_average, machine_info, table, write_json

limit_blas_threads()

import numpy as np  # noqa: E402

from muscle_core import Chain, Muscle, simulate  # noqa: E402

SETTINGS: list[dict[str, object]] = [
    {"chi_bm": 0.0},  # the paper's muscle
    *({"chi_bm": x, "kappa_ratio": k} for x in (0.01, 0.05, 0.3) for k in (100.0, 1000.0, 1e4)),
    {"chi_bm": 0.05, "kappa_ratio": 1000.0, "curves": "degroote2016"},
    {"chi_bm": 0.05, "kappa_ratio": 1000.0, "curves": "thelen2003"},
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=17)
    ap.add_argument("--budget", type=float, default=20.0, help="seconds per run")
    ap.add_argument("--out", default="overdamped_stiff")
    a = ap.parse_args()
    rows, records = [], []
    for mu in SETTINGS:
        chain = Chain(Muscle(**mu), segments=a.segments, lambda_m=1.15, model="overdamped")
        got = {}
        for method in ("rk45", "auto"):
            start = time.perf_counter()
            res = simulate(chain, method=method, wall_time=a.budget)
            got[method] = (res, time.perf_counter() - start)
        diff = None
        if all(r.success for r, _ in got.values()):
            diff = float(np.abs(got["rk45"][0].stretch - got["auto"][0].stretch).max())
        record: dict[str, object] = {"muscle": mu, "max_stretch_difference": diff}
        cells: list[object] = [", ".join(f"{k}={v:g}" if isinstance(v, float) else str(v)
                                         for k, v in mu.items())]  # fmt: skip
        for method, (res, wall) in got.items():
            record[method] = {
                "method": res.method,
                "success": res.success,
                "t_reached": float(res.t[-1]),
                "steps": res.n_steps,
                "wall_seconds": wall,
            }
            cells.append(f"{wall:.1f} s" if res.success else f"t = {res.t[-1]:.3g} s")
            cells.append(res.method.removesuffix("-overdamped"))
        cells.append("-" if diff is None else f"{diff:.1e}")
        rows.append(cells)
        records.append(record)
        print(table(["muscle", "rk45", "", "auto", "chose", "max diff"], rows[-1:]), flush=True)
    print()
    print(table(["muscle", "rk45", "", "auto", "chose", "max diff"], rows))
    path = write_json(
        a.out,
        {
            "machine": machine_info(),
            "load_average": load_average(),
            "segments": a.segments,
            "budget_seconds": a.budget,
            "runs": records,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
