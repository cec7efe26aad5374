"""The closed-form spectra: time at N = 10^6, and a check against dense eigenvalues.

Timing (bar (iii) of issue 2, item 11: the spectrum at N = 10^6 in <= 0.2 s): the
median of 15 runs each of ``damped_spectrum(chain)``, ``undamped_spectrum(chain)``
and of both in a row (the bar's case), ``chain = Chain(segments=10**6)`` built once,
after one untimed warm-up call.

Check, for N <= 200 and lambda_M in {0.85, 1.15, 1.45}: the eigenvalues of the full
dense Jacobian at the uniform state, by ``numpy.linalg.eigvals``. The Jacobian is
written here in SI units straight from the linearised chain (u and v in m and m/s):

    J = [[0, I], [K/(l_s m_i) D0, C/(l_s eps0 m_i) D0]],   D0 = tridiag(1, -2, 1),

with K = dF/dlambda and C = dF/de at (lambda_M, 0) from ``muscle_core.curves``; C = 0
for the paper's undamped spectrum. Closed-form and dense eigenvalues are paired by an
optimal assignment; reported is the largest relative error |z - z_dense| / |z_dense|,
separately over slow roots (|z| < 1e3 1/s) and fast ones (their magnitudes differ by
up to seven orders), and the largest real part (the predicted growth rate) both ways.

    python benchmarks/spectrum.py
"""

from __future__ import annotations

import argparse
import time

import _common

_common.limit_blas_threads()

import numpy as np  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

from muscle_core.chain import Chain  # noqa: E402
from muscle_core.curves import get_family  # noqa: E402
from muscle_core.stability import damped_spectrum, undamped_spectrum  # noqa: E402

BAR_S = 0.2
SLOW = 1e3  # 1/s


def dense_jacobian(chain: Chain, damped: bool) -> np.ndarray:
    mu = chain.muscle
    fam = get_family(mu.curves)
    lam = np.array([chain.lambda_m])
    zero = np.array([0.0])
    fa, dfa = fam.active.value_and_derivative(lam)
    dfp = fam.passive.value_and_derivative(lam)[1]
    fv, dfv = fam.velocity.value_and_derivative(zero)
    k = mu.f0 * float(dfa[0] * fv[0] + dfp[0])
    c = mu.f0 * float(fa[0] * dfv[0]) if damped else 0.0
    n = chain.segments
    ls = mu.length / n
    m_i = mu.density * (mu.f0 / mu.sigma0) * mu.length / (n - 1)
    d0 = -2.0 * np.eye(n - 1) + np.eye(n - 1, k=1) + np.eye(n - 1, k=-1)
    z = np.zeros((n - 1, n - 1))
    return np.block([[z, np.eye(n - 1)], [k / (ls * m_i) * d0, c / (ls * mu.eps0 * m_i) * d0]])


def compare(closed: np.ndarray, dense: np.ndarray) -> dict:
    cost = np.abs(closed[:, None] - dense[None, :])
    i, j = linear_sum_assignment(cost)
    rel = np.abs(closed[i] - dense[j]) / np.maximum(np.abs(dense[j]), 1e-300)
    slow = np.abs(dense[j]) < SLOW
    return {
        "count": int(closed.size),
        "max_rel_error_slow": float(rel[slow].max()) if slow.any() else None,
        "max_rel_error_fast": float(rel[~slow].max()) if (~slow).any() else None,
        "max_real_closed": float(closed.real.max()),
        "max_real_dense": float(dense.real.max()),
    }


def timing(segments: int, repeats: int = 15) -> dict:
    start = time.perf_counter()
    chain = Chain(segments=segments)
    build = time.perf_counter() - start
    out: dict = {"segments": segments, "chain_construction_s": build}
    fns = {
        "damped": lambda: damped_spectrum(chain),
        "undamped": lambda: undamped_spectrum(chain),
        "both": lambda: (damped_spectrum(chain), undamped_spectrum(chain)),
    }
    for name, fn in fns.items():
        out[name] = _common.summary(_common.timed_runs(fn, repeats, warmup=1))
    d = damped_spectrum(chain)
    out["eigenvalues_each"] = int(d.size)
    out["all_finite"] = bool(
        np.all(np.isfinite(d)) and np.all(np.isfinite(undamped_spectrum(chain)))
    )
    out["bar_s"] = BAR_S
    out["passes"] = out["both"]["median"] <= BAR_S
    return out


def checks() -> list[dict]:
    rows = []
    for n in (5, 17, 50, 100, 200):
        for lam in (0.85, 1.15, 1.45):
            chain = Chain(segments=n, lambda_m=lam)
            for damped in (True, False):
                start = time.perf_counter()
                dense = np.linalg.eigvals(dense_jacobian(chain, damped))
                t_dense = time.perf_counter() - start
                start = time.perf_counter()
                closed = damped_spectrum(chain) if damped else undamped_spectrum(chain)
                t_closed = time.perf_counter() - start
                r = compare(closed, dense)
                r.update(
                    segments=n,
                    lambda_m=lam,
                    spectrum="damped" if damped else "undamped",
                    dense_s=t_dense,
                    closed_s=t_closed,
                )
                rows.append(r)
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--segments", type=int, default=1_000_000)
    a = p.parse_args(argv)
    results: dict = {"machine": _common.machine_info()}
    print(f"load average at start: {results['machine']['load_average']}", flush=True)
    results["timing"] = t = timing(a.segments)
    results["dense_check"] = rows = checks()
    results["load_average_end"] = _common.load_average()

    print(f"\nClosed-form spectra at N = {a.segments} ({t['eigenvalues_each']} eigenvalues each):")
    print(
        _common.table(
            ["spectrum", "median", "min", "max", "runs"],
            [
                [k, *(_common.seconds(t[k][s]) for s in ("median", "min", "max")), t[k]["runs"]]
                for k in ("damped", "undamped", "both")
            ],
        )
    )
    print(f"(Chain(segments={a.segments}) itself: {_common.seconds(t['chain_construction_s'])})")
    print("\nAgainst dense numpy eigenvalues of the full SI Jacobian:")
    print(
        _common.table(
            [
                "N",
                "λ_M",
                "spectrum",
                "rel err slow",
                "rel err fast",
                "max Re closed",
                "max Re dense",
                "dense",
                "closed",
            ],
            [
                [
                    r["segments"],
                    r["lambda_m"],
                    r["spectrum"],
                    r["max_rel_error_slow"] if r["max_rel_error_slow"] is not None else "-",
                    r["max_rel_error_fast"] if r["max_rel_error_fast"] is not None else "-",
                    r["max_real_closed"],
                    r["max_real_dense"],
                    _common.seconds(r["dense_s"]),
                    _common.seconds(r["closed_s"]),
                ]
                for r in rows
            ],
        )
    )
    worst = max(max(r["max_rel_error_slow"] or 0.0, r["max_rel_error_fast"] or 0.0) for r in rows)
    results["worst_rel_error"] = worst
    verdict = "PASS" if t["passes"] else "FAIL"
    print(
        f"\nBar (iii) [{verdict}]: both spectra at N = {a.segments} in "
        f"{_common.seconds(t['both']['median'])} (median of {t['both']['runs']}; bar 0.2 s)."
    )
    print(f"Worst relative eigenvalue error against dense, N <= 200: {worst:.1e}")
    print(
        f"load average: start {results['machine']['load_average']}, "
        f"end {results['load_average_end']}"
    )
    print(f"wrote {_common.write_json('spectrum', results)}")


if __name__ == "__main__":
    main()
