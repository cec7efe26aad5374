"""Parameter studies: linear-map points per second, ensemble simulations per second.

Linear map (``muscle_core.sweep.linear_map``, closed form, O(1) per point):

* the dashboard's map, lambda_M x chi_BM = 121 x 61 points (N = 17);
* a 6-D grid over curves (3) x N (5, 17, 100, 1000) x activation (5) x kappa/sigma0
  (4) x chi_BM (50) x lambda_M (500) = 6,000,000 points;
* the naive peers, what a researcher writes first, on random points of those grids,
  the same inputs: (a) a loop of ``muscle_core.stability.report(Chain(...))`` (the full
  O(N) damped spectrum per point); (b) a loop of ``numpy.linalg.eigvals`` of the dense
  linearised Jacobian, written here from the paper's Appendix A with the damping term
  (N <= 100 only: the dense eigenproblem is O(N^3)). Points per second of each and the
  largest difference of growth rate from the map.

Ensembles (``ensemble_map``), the same 96 simulations each time (lambda_M 0.8 .. 1.5 in
12 steps x chi_BM {0, 0.0015} x 4 seeds, the paper's chain N = 17, t_end = 6 s):

* on a ``distributed.LocalCluster`` with 1 and with 2 worker processes (one thread
  each), started before the clock and kept across repeats (the Dask path,
  ``scheduler=address``);
* locally, serial in this process (``workers=1``) and in the default process pool
  (``workers=2``), whose start-up (spawning the workers) is inside each run, as a user
  pays it;
* simulations per second (median of the repeats) and whether every executor gave the
  same answers as the serial run.

    python benchmarks/sweep_bench.py [--repeats 5] [--ensemble-repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import _common

_common.limit_blas_threads()

import numpy as np  # noqa: E402

from muscle_core import Chain, Muscle  # noqa: E402
from muscle_core.stability import report  # noqa: E402
from muscle_core.sweep import ensemble_map, linear_map  # noqa: E402

DASHBOARD = {"lambda_m": np.linspace(0.5, 1.7, 121), "chi_bm": np.linspace(0.0, 0.003, 61)}
BIG = {
    "curves": ["sfu", "degroote2016", "thelen2003"],
    "segments": [5, 17, 100, 1000],
    "activation": np.linspace(0.2, 1.0, 5),
    "kappa_ratio": [1.0, 5.0, 10.0, 50.0],
    "chi_bm": np.linspace(0.0, 0.003, 50),
    "lambda_m": np.linspace(0.5, 1.7, 500),
}
ENSEMBLE = {"lambda_m": np.linspace(0.8, 1.5, 12), "chi_bm": [0.0, 0.0015]}
SEEDS = 4
COMPARED = ("success", "split", "nonlinear_stable", "time_to_split", "spread_final")


def points(axes: dict) -> int:
    return int(np.prod([len(v) for v in axes.values()]))


def bench_linear(name: str, axes: dict, repeats: int) -> dict:
    times = _common.timed_runs(lambda: linear_map(axes), repeats)
    n = points(axes)
    med = statistics.median(times)
    return {
        "grid": name,
        "points": n,
        "dims": {k: len(v) for k, v in axes.items()},
        "wall_s": _common.summary(times),
        "points_per_second": n / med,
    }


def paper_jacobian(chain: Chain) -> np.ndarray:
    """J(0, 0) of Appendix A in SI units (u, v), with the force-velocity term kept."""
    mu = chain.muscle
    n, ls, mi = chain.segments, chain.segment_length, chain.node_mass
    _, k, d = mu.force_and_derivatives(np.array([chain.lambda_m]), np.array([0.0]))
    c = float(d[0]) / mu.eps0
    d0 = -2.0 * np.eye(n - 1) + np.eye(n - 1, k=1) + np.eye(n - 1, k=-1)
    z = np.zeros((n - 1, n - 1))
    return np.block([[z, np.eye(n - 1)], [float(k[0]) / (ls * mi) * d0, c / (ls * mi) * d0]])


def sample_points(axes: dict, count: int, rng: np.random.Generator, max_n: int | None) -> list:
    out = []
    while len(out) < count:
        pick = {k: v[int(rng.integers(len(v)))] for k, v in axes.items()}
        if max_n is not None and int(pick.get("segments", 17)) > max_n:
            continue
        out.append(pick)
    return out


def chain_at(pick: dict) -> Chain:
    m = {k: pick[k] for k in ("curves", "activation", "kappa_ratio", "chi_bm") if k in pick}
    m = {k: (str(v) if k == "curves" else float(v)) for k, v in m.items()}
    return Chain(
        Muscle(**m), lambda_m=float(pick["lambda_m"]), segments=int(pick.get("segments", 17))
    )


def bench_peers(name: str, axes: dict, count: int, seed: int) -> dict:
    ds = linear_map(axes)
    rng = np.random.default_rng(seed)
    picks = sample_points(axes, count, rng, None)
    eig_picks = sample_points(axes, max(count // 4, 20), rng, 100)
    start = time.perf_counter()
    spectra = [report(chain_at(p)).growth_rate_predicted for p in picks]
    t_report = time.perf_counter() - start
    start = time.perf_counter()
    eigs = [float(np.linalg.eigvals(paper_jacobian(chain_at(p))).real.max()) for p in eig_picks]
    t_eig = time.perf_counter() - start
    ours = [float(ds["growth_rate"].sel(p)) for p in picks]
    ours_e = [float(ds["growth_rate"].sel(p)) for p in eig_picks]
    d_rep = [abs(a - b) for a, b in zip(ours, spectra, strict=True)]
    d_eig = [abs(a - b) for a, b in zip(ours_e, eigs, strict=True)]
    rel_rep = [d / max(abs(b), 1e-12) for d, b in zip(d_rep, spectra, strict=True)]
    rel_eig = [d / max(abs(b), 1e-12) for d, b in zip(d_eig, eigs, strict=True)]
    return {
        "grid": name,
        "report_loop": {
            "points": len(picks),
            "wall_s": t_report,
            "points_per_second": len(picks) / t_report,
            "max_abs_diff_growth_rate": max(d_rep),
            "max_rel_diff_growth_rate": max(rel_rep),
        },
        "dense_eigvals_loop": {
            "points": len(eig_picks),
            "max_segments": 100,
            "wall_s": t_eig,
            "points_per_second": len(eig_picks) / t_eig,
            "max_abs_diff_growth_rate": max(d_eig),
            "max_rel_diff_growth_rate": max(rel_eig),
        },
    }


def run_ensemble(base: Chain, **kw) -> tuple[float, object]:
    start = time.perf_counter()
    ds = ensemble_map(ENSEMBLE, SEEDS, base, **kw)
    return time.perf_counter() - start, ds


def same_answers(a, b) -> dict:
    out = {}
    for v in COMPARED:
        x, y = a[v].values, b[v].values
        both_nan = np.isnan(x) & np.isnan(y)
        diff = np.where(both_nan, 0.0, np.abs(x - y))
        out[v] = float(np.nanmax(np.where(np.isnan(diff), np.inf, diff)))
    return out


def bench_ensembles(repeats: int) -> dict:
    from distributed import Client, LocalCluster

    base = Chain()  # the paper's chain: N = 17, t_end = 6 s, 201 frames
    sims = points(ENSEMBLE) * SEEDS
    runs: dict[str, dict] = {}

    def record(label: str, walls: list[float], ds, ref, extra: dict | None = None) -> None:
        runs[label] = {
            "simulations": sims,
            "wall_s": _common.summary(walls),
            "simulations_per_second": sims / statistics.median(walls),
            "complete": bool(ds.attrs["complete"]),
            "max_diff_vs_serial": same_answers(ds, ref) if ref is not None else None,
            **(extra or {}),
        }
        print(f"  {label}: {sims / statistics.median(walls):.1f} sims/s", flush=True)

    walls, ref = [], None
    for _ in range(repeats):
        w, ds = run_ensemble(base, workers=1)
        walls.append(w)
        ref = ds
    solve = float(np.nansum(ref["wall_time"].values))
    record("local serial (workers=1)", walls, ref, None, {"sum_of_solve_s": solve})

    walls = []
    for _ in range(repeats):
        w, ds = run_ensemble(base, workers=2)
        walls.append(w)
    record("local process pool (workers=2, start-up included)", walls, ds, ref)

    for n in (1, 2):
        start = time.perf_counter()
        with (
            LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            Client(cluster) as client,
        ):
            client.wait_for_workers(n)
            startup = time.perf_counter() - start
            address = cluster.scheduler_address
            run_ensemble(base, scheduler=address)  # warm: workers import muscle_core
            walls = []
            for _ in range(repeats):
                w, ds = run_ensemble(base, scheduler=address)
                walls.append(w)
        record(
            f"dask LocalCluster, {n} worker process{'es' if n > 1 else ''}",
            walls,
            ds,
            ref,
            {"cluster_startup_s": startup},
        )
    return {
        "grid": {k: [float(x) for x in v] for k, v in ENSEMBLE.items()},
        "seeds": SEEDS,
        "chain": {"segments": base.segments, "t_end": base.t_end, "frames": base.frames},
        "runs": runs,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="timed runs of each linear map")
    p.add_argument("--ensemble-repeats", type=int, default=3, help="timed runs per executor")
    p.add_argument("--peer-points", type=int, default=400, help="points for the naive peers")
    p.add_argument("--skip-ensembles", action="store_true")
    a = p.parse_args(argv)
    results: dict = {"machine": _common.machine_info()}
    print(f"load average at start: {results['machine']['load_average']}", flush=True)
    results["linear"] = [
        bench_linear("dashboard 121 x 61", DASHBOARD, a.repeats),
        bench_linear("6-D grid", BIG, a.repeats),
    ]
    results["linear_peers"] = [
        bench_peers("dashboard 121 x 61", DASHBOARD, a.peer_points, 1),
        bench_peers("6-D grid", BIG, a.peer_points, 2),
    ]
    if not a.skip_ensembles:
        print("ensembles:", flush=True)
        results["ensembles"] = bench_ensembles(a.ensemble_repeats)
    results["load_average_end"] = _common.load_average()

    rows = [
        [r["grid"], r["points"], _common.seconds(r["wall_s"]["median"]), r["points_per_second"]]
        for r in results["linear"]
    ]
    print("\nlinear map (closed form)")
    print(_common.table(["grid", "points", "median wall", "points/s"], rows))
    rows = []
    for r, lin in zip(results["linear_peers"], results["linear"], strict=True):
        for key, label in (("report_loop", "report() loop"), ("dense_eigvals_loop", "eigvals")):
            q = r[key]
            rows.append(
                [
                    r["grid"],
                    label,
                    q["points"],
                    q["points_per_second"],
                    lin["points_per_second"] / q["points_per_second"],
                    q["max_abs_diff_growth_rate"],
                    q["max_rel_diff_growth_rate"],
                ]
            )
    print("\nnaive peers on the same points")
    print(
        _common.table(
            ["grid", "peer", "points", "points/s", "map speed-up", "max |dg|", "max rel"], rows
        )
    )
    if "ensembles" in results:
        rows = []
        for label, r in results["ensembles"]["runs"].items():
            diff = r["max_diff_vs_serial"]
            worst = max(diff.values()) if diff else 0.0
            rows.append(
                [label, r["simulations"], _common.seconds(r["wall_s"]["median"]),
                 r["simulations_per_second"], worst]
            )  # fmt: skip
        print("\nensembles (96 simulations, N = 17, t_end = 6 s)")
        print(
            _common.table(["executor", "sims", "median wall", "sims/s", "max diff vs serial"], rows)
        )
    print(
        f"\nload average: start {results['machine']['load_average']}, end "
        f"{results['load_average_end']}"
    )
    print(f"wrote {_common.write_json('sweep_bench', results)}")


if __name__ == "__main__":
    main()
