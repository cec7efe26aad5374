"""The chain's right-hand side and Jacobian compiled (muscle_core.kernels) against numpy.

In the same process, for each N: one right-hand-side call and one banded Jacobian (best
of 5 x 2000 calls each) and one
dashboard run (``simulate`` with the defaults, lambda_M = 1.15: a split; median of
``--repeats``), with ``ChainODE(compiled=True)`` and with the numpy path (the peer). Also
the first call in a fresh process: compiling, with numba's on-disk cache in place, and on
the numpy path (what numba's import and cache cost a short CLI run). And a muscle's dips
(``Muscle.dips``: a scan and a bisection of the static slope, what a chi_BM move of the
dashboard computes anew) with the compiled static slope and with numpy's (median of 50).

    python benchmarks/kernels.py [--segments 17 200 1000] [--repeats 9]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from functools import partial

import _common

_common.limit_blas_threads()

import numpy as np  # noqa: E402

import muscle_core.chain as chain_mod  # noqa: E402
import muscle_core.muscle as muscle_mod  # noqa: E402
from muscle_core import Chain, Muscle, kernels, simulate  # noqa: E402
from muscle_core.chain import ChainODE  # noqa: E402

FIRST_CALL = """
import time; t = time.perf_counter()
from muscle_core import Chain, Muscle, simulate
simulate(Chain(Muscle(), segments=5, t_end=0.1))
print(time.perf_counter() - t)
"""


def per_call(segments: int, compiled: bool, jacobian: bool = False) -> float:
    ode = ChainODE(Chain(Muscle(), segments=segments, lambda_m=1.15), compiled=compiled)
    y = np.random.default_rng(0).normal(size=ode.size) * 1e-3
    out = np.empty(ode.size)

    def call() -> object:
        return ode.jac_banded(0.0, y) if jacobian else ode.rhs(0.0, y, out)

    return min(timeit.repeat(call, number=2000, repeat=5)) / 2000


def per_run(segments: int, compiled: bool, repeats: int) -> float:
    chain = Chain(Muscle(), segments=segments, lambda_m=1.15)
    orig = chain_mod.ChainODE
    chain_mod.ChainODE = partial(ChainODE, compiled=compiled)  # type: ignore[misc]
    try:
        return statistics.median(_common.timed_runs(lambda: simulate(chain), repeats))
    finally:
        chain_mod.ChainODE = orig  # type: ignore[misc]


def dips_time(chi_bm: float, compiled: bool) -> float:
    """Median s of ``Muscle(chi_bm=chi_bm).dips()``; the numpy static slope unless compiled."""
    muscle = Muscle(chi_bm=chi_bm)
    orig = muscle_mod.static_slope
    if not compiled:
        muscle_mod.static_slope = lambda _m: None  # type: ignore[assignment]
    try:
        return statistics.median(_common.timed_runs(muscle.dips, 50))
    finally:
        muscle_mod.static_slope = orig


def first_call(cache_dir: str | None) -> float:
    """A fresh process's import and first small run (s), numba's cache in cache_dir (None:
    the numpy path, MUSCLE_CORE_JIT=0)."""
    env = _common.child_env()
    if cache_dir is None:
        env["MUSCLE_CORE_JIT"] = "0"
    else:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run(
        [sys.executable, "-c", FIRST_CALL], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--segments", type=int, nargs="+", default=[17, 200, 1000])
    p.add_argument("--repeats", type=int, default=9)
    a = p.parse_args()
    if not kernels.enabled():
        print("numba is not available (or MUSCLE_CORE_JIT=0): nothing to compare")
        return 1
    load0 = _common.load_average()
    rows, results = [], []
    for n in a.segments:
        r = {
            "segments": n,
            "rhs_numpy_us": 1e6 * per_call(n, False),
            "rhs_compiled_us": 1e6 * per_call(n, True),
            "jac_numpy_us": 1e6 * per_call(n, False, jacobian=True),
            "jac_compiled_us": 1e6 * per_call(n, True, jacobian=True),
            "run_numpy_ms": 1e3 * per_run(n, False, a.repeats),
            "run_compiled_ms": 1e3 * per_run(n, True, a.repeats),
        }
        results.append(r)
        rows.append(
            [
                n,
                f"{r['rhs_numpy_us']:.1f} us",
                f"{r['rhs_compiled_us']:.1f} us",
                f"{r['jac_numpy_us']:.1f} us",
                f"{r['jac_compiled_us']:.1f} us",
                f"{r['run_numpy_ms']:.1f} ms",
                f"{r['run_compiled_ms']:.1f} ms",
                f"{r['run_numpy_ms'] / r['run_compiled_ms']:.1f}x",
            ]
        )
    dips = {
        f"chi_bm={chi}": {
            "numpy_ms": 1e3 * dips_time(chi, False),
            "compiled_ms": 1e3 * dips_time(chi, True),
        }
        for chi in (0.0, 0.004)
    }
    with tempfile.TemporaryDirectory() as tmp:
        cold = first_call(tmp)  # an empty cache: compiles and fills it
        warm = statistics.median(first_call(tmp) for _ in range(3))
    plain = statistics.median(first_call(None) for _ in range(3))
    head = ["N", "rhs numpy", "rhs compiled", "jac numpy", "jac compiled"]
    print(_common.table([*head, "run numpy", "run compiled", ""], rows))
    print(
        f"fresh process, import + first run: {cold:.2f} s compiling, {warm:.2f} s from "
        f"numba's cache, {plain:.2f} s on the numpy path"
    )
    for name, d in dips.items():
        print(
            f"Muscle({name}).dips(): {d['numpy_ms']:.2f} ms numpy, "
            f"{d['compiled_ms']:.2f} ms compiled"
        )
    print(f"load average: before {load0}, after {_common.load_average()}")
    path = _common.write_json(
        "kernels",
        {
            "machine": _common.machine_info(),
            "load_before": load0,
            "load_after": _common.load_average(),
            "results": results,
            "dips": dips,
            "first_call_s": {"compiling": cold, "from_cache": warm, "numpy_path": plain},
            "when": time.strftime("%Y-%m-%d %H:%M:%S"),
        },
    )
    print(f"wrote {path.relative_to(_common.ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
