"""The overdamped chain far from the paper's muscle: ``method="auto"`` (RK45, or BDF with
the exact Jacobian where a stiff base material needs it) against plain RK45 (the method
it had before) and the naive peer (scipy's Radau with its finite-difference Jacobian on
the same right-hand side, with numpy's balance rather than the compiled one), in the same
run.

Each setting runs once per method (a run lasts up to the budget, so no medians) with
the same wall-time budget; the table gives the time to t_end = 6 s, or how far the run
got within the budget, and where auto and RK45 both reached t_end the largest stretch
difference between them.

    python benchmarks/overdamped_stiff.py                 # N = 17, 20 s budget
    python benchmarks/overdamped_stiff.py --budget 5      # a quicker look
"""

from __future__ import annotations

import argparse
import time

from _common import limit_blas_threads, load_average, machine_info, table, write_json

limit_blas_threads()

import numpy as np  # noqa: E402
from scipy.integrate import Radau  # noqa: E402

from muscle_core import Chain, Muscle, kernels, simulate  # noqa: E402
from muscle_core.integrate import step_through  # noqa: E402
from muscle_core.overdamped import DEFAULT_RTOL, OverdampedChain, default_atol  # noqa: E402
from muscle_core.runcontrol import Status, Watch  # noqa: E402

HEADERS = ["muscle", "rk45", "", "auto", "chose", "naive Radau", "auto - rk45"]
SETTINGS: list[dict[str, object]] = [
    {"chi_bm": 0.0},  # the paper's muscle
    *({"chi_bm": x, "kappa_ratio": k} for x in (0.01, 0.05, 0.3) for k in (100.0, 1000.0, 1e4)),
    *(
        {"chi_bm": x, "kappa_ratio": k, "curves": c}
        for c in ("degroote2016", "thelen2003")
        for x, k in ((0.005, 100.0), (0.05, 1000.0), (0.3, 1e4))
    ),
]


def naive(chain: Chain, budget: float) -> tuple[bool, float, float]:
    """Radau with scipy's finite-difference Jacobian on numpy's balance (as a researcher
    writes it first: not the compiled one), (reached t_end, t reached, seconds)."""
    model, lam_m = OverdampedChain(chain), chain.lambda_m
    model._balance = None  # numpy's OverdampedChain.rates, for every family
    model._tension = None
    t_eval = np.linspace(0.0, chain.t_end, chain.frames)
    start = time.perf_counter()
    solver = Radau(
        lambda t, d: model.rhs(t, d + lam_m),
        0.0,
        chain.initial_stretch() - lam_m,
        chain.t_end,
        rtol=DEFAULT_RTOL,
        atol=default_atol(chain, DEFAULT_RTOL),
    )
    t, _, status, _ = step_through(solver, t_eval, Watch(10**9, budget, None))
    return status == Status.REACHED_END, float(t[-1]), time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=17)
    ap.add_argument("--budget", type=float, default=20.0, help="seconds per run")
    ap.add_argument("--out", default="overdamped_stiff")
    a = ap.parse_args()
    # the compiled kernels loaded (or compiled) before any run is timed
    if hasattr(kernels, "overdamped_balance"):  # a checkout before it: numpy's balance
        kernels.warm(balance=True)
    kernels.warm()
    rows, records = [], []
    for mu in SETTINGS:
        chain = Chain(Muscle(**mu), segments=a.segments, lambda_m=1.15, model="overdamped")
        got = {}
        for method in ("rk45", "auto"):
            start = time.perf_counter()
            res = simulate(chain, method=method, wall_time=a.budget)
            got[method] = (res, time.perf_counter() - start)
        ok, t_naive, wall_naive = naive(chain, a.budget)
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
            cells.append(f"{wall:.3g} s" if res.success else f"t = {res.t[-1]:.3g} s")
            cells.append(res.method.removesuffix("-overdamped"))
        record["naive_radau_fd"] = {"success": ok, "t_reached": t_naive, "wall_seconds": wall_naive}
        cells.append(f"{wall_naive:.3g} s" if ok else f"t = {t_naive:.3g} s")
        cells.append("-" if diff is None else f"{diff:.1e}")
        rows.append(cells)
        records.append(record)
        print(table(HEADERS, rows[-1:]), flush=True)
    print()
    print(table(HEADERS, rows))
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
