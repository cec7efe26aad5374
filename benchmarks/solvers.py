"""Our solver against the naive peer, and scipy's stiff methods against CVODE.

Per case (N = 17, 100, 1000 at the default t_end = 6 s, and the bar's case N = 200 at
t_end = 2 s; lambda_M = 1.15, seed 0, 201 frames):

* whole processes, ours then the peer's in each of up to 5 rounds (the peer 3 times,
  once if it takes over 30 s): ``python benchmarks/job_ours.py`` against
  ``python benchmarks/naive.py`` (solve_ivp Radau, dense finite-difference Jacobian),
  each doing import, set-up, solve, save; the peer capped at ``--cap`` s per process;
* solve-only, in this process, in rounds of several warm ``simulate(chain)`` runs
  followed by one ``naive.solve``, so that load on the shared machine hits both
  alike (20 runs of ours in all, 5 at N = 1000; the peer only if a fresh run of it
  took under 30 s, else its fresh process's own solve time is quoted, marked *);
* ratios of medians, and the median of the per-round paired ratios;
* the largest |stretch difference| between the two at the 201 common output times,
  and each side's largest error against a reference (CVODE at rtol 1e-9, atol 1e-11).

Then, for N = 17 and the bar's N = 200 case, every inertial method
(``muscle_core.integrate.METHODS``: CVODE, the compiled Rodas3, scipy's BDF, Radau and
LSODA), all with our analytic Jacobian (``simulate(chain, method=...)``).

The bars of issue 2, item 11, checked here: (i) at N = 200 and 2 s, >= 50x faster
than the peer, whole process against whole process, answers equal to 1e-3; (ii) the
default run ``simulate(Chain())`` in <= 20 ms in-process (median of >= 20 warm runs).
Bar (iii) is in spectrum.py.

    python benchmarks/solvers.py [--cap 600] [--skip-1000]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import _common

_common.limit_blas_threads()

import naive  # noqa: E402
import numpy as np  # noqa: E402

from muscle_core import Chain, simulate  # noqa: E402
from muscle_core.integrate import METHODS  # noqa: E402

HERE = Path(__file__).resolve().parent
PY = sys.executable
REF_RTOL, REF_ATOL = 1e-9, 1e-11
EQUAL_TO = 1e-3
BAR_SPEEDUP = 50.0
BAR_DEFAULT_S = 0.020

CASES = [
    {"label": "N=17", "segments": 17, "t_end": 6.0},
    {"label": "N=100", "segments": 100, "t_end": 6.0},
    {"label": "N=200, 2 s (bar)", "segments": 200, "t_end": 2.0, "bar": True},
    {"label": "N=1000", "segments": 1000, "t_end": 6.0},
]


def _args(case: dict) -> list[str]:
    return ["--segments", str(case["segments"]), "--t-end", str(case["t_end"])]


def check_same_inputs(chain: Chain) -> None:
    """The peer writes its constants out independently; make sure they are ours."""
    mu = chain.muscle
    pairs = {
        "L_opt": (naive.L_OPT, mu.length),
        "F0": (naive.F0, mu.f0),
        "eps0": (naive.EPS0, mu.eps0),
        "sigma0": (naive.SIGMA0, mu.sigma0),
        "rho0": (naive.RHO0, mu.density),
    }
    bad = {k: v for k, v in pairs.items() if v[0] != v[1]}
    if bad or mu.curves != "sfu" or mu.chi_bm != 0.0 or mu.activation != 1.0:
        raise SystemExit(f"peer and chain disagree on inputs: {bad}")
    _, y0, _, stretch, _ = naive.make_problem(chain.segments, lambda_m=chain.lambda_m)
    # same eta; the stretches may differ in the last bits through the SI round trip
    diff = np.abs(stretch(y0[:, None])[0] - chain.initial_stretch()).max()
    if diff > 1e-12:
        raise SystemExit(f"peer and chain start apart by {diff:g} in stretch")


def bench_case(case: dict, cap: float, tmp: Path) -> dict:
    n, t_end = case["segments"], case["t_end"]
    chain = Chain(segments=n, t_end=t_end)
    check_same_inputs(chain)
    out: dict = {"label": case["label"], "segments": n, "t_end": t_end, "frames": chain.frames}
    print(f"\n== {case['label']} ==", flush=True)

    # ours: the answer (and a warm-up)
    res = simulate(chain)
    ours = {
        "method": res.method,
        "success": res.success,
        "steps": res.n_steps,
        "rhs_evaluations": res.n_rhs,
        "jacobian_evaluations": res.n_jac,
    }

    # reference
    start = time.perf_counter()
    ref = simulate(chain, rtol=REF_RTOL, atol=REF_ATOL)
    out["reference"] = {
        "method": ref.method,
        "rtol": REF_RTOL,
        "atol": REF_ATOL,
        "success": ref.success,
        "rhs_evaluations": ref.n_rhs,
        "wall_s": time.perf_counter() - start,
    }
    ours["max_error_vs_reference"] = float(np.abs(res.stretch - ref.stretch).max())

    # whole processes, ours and the peer's, interleaved so that load hits both alike
    ours_proc: list[float] = []
    peer_proc: list[float] = []
    proc_pairs: list[float] = []
    peer_solve_child: list[float] = []
    peer_npz = tmp / f"peer{n}.npz"
    peer_info: dict = {"cap_s": cap, "capped": False}
    for i in range(5):
        r = _common.run_process(
            [PY, str(HERE / "job_ours.py"), *_args(case), "--out", str(tmp / f"ours{n}.npz")], cap
        )
        ours_proc.append(r["wall"])
        if peer_info["capped"] or (i > 0 and (peer_proc[0] > 30.0 or i >= 3)):
            continue
        r = _common.run_process(
            [PY, str(HERE / "naive.py"), *_args(case), "--out", str(peer_npz)], cap
        )
        if r["timed_out"]:
            peer_info["capped"] = True
            print(f"peer process hit the cap of {cap:.0f} s", flush=True)
            continue
        peer_proc.append(r["wall"])
        proc_pairs.append(r["wall"] / ours_proc[-1])
        with np.load(peer_npz) as z:
            peer_solve_child.append(float(z["wall"]))
            if i == 0:
                peer_stretch = z["stretch"]
                peer_info.update(
                    success=bool(z["success"]),
                    rhs_calls=int(z["rhs_calls"]),
                    nfev=int(z["nfev"]),
                    njev=int(z["njev"]),
                    nlu=int(z["nlu"]),
                )
        print(f"peer process {i + 1}: {_common.seconds(r['wall'])}", flush=True)
    ours["process_s"] = _common.summary(ours_proc)
    print(f"ours process: {_common.seconds(ours['process_s']['median'])}", flush=True)

    # in-process solves, interleaved in rounds: m runs of ours, then one of the peer
    target = 20 if n <= 200 else 5
    fast_peer = not peer_info["capped"] and peer_solve_child[0] < 30.0
    if fast_peer:
        first = peer_solve_child[0]
        rounds = 5 if first < 2.0 else 3 if first < 10.0 else 1
    else:
        rounds = 1
    m = -(-target // rounds)
    ours_t: list[float] = []
    peer_t: list[float] = []
    solve_pairs: list[float] = []
    for _ in range(rounds):
        mine = _common.timed_runs(lambda: simulate(chain), m, warmup=0)
        ours_t += mine
        if fast_peer:
            peer_t += _common.timed_runs(lambda: naive.solve(n, t_end), 1, warmup=0)
            solve_pairs.append(peer_t[-1] / float(np.median(mine)))
    ours["solve_s"] = _common.summary(ours_t)
    print(f"ours in-process: {_common.seconds(ours['solve_s']['median'])}", flush=True)

    if not peer_info["capped"]:
        peer_info["process_s"] = _common.summary(peer_proc)
        peer_info["solve_s_fresh_process"] = _common.summary(peer_solve_child)
        if fast_peer:
            peer_info["solve_s"] = _common.summary(peer_t)
            peer_info["solve_s_source"] = "in-process, interleaved with ours"
        else:
            peer_info["solve_s"] = peer_info["solve_s_fresh_process"]
            peer_info["solve_s_source"] = "fresh process (too slow to repeat in-process)"
        where = "in-process" if fast_peer else "solve in its fresh process"
        print(f"peer {where}: {_common.seconds(peer_info['solve_s']['median'])}", flush=True)
        diff = np.abs(peer_stretch - res.stretch)
        j = np.unravel_index(int(diff.argmax()), diff.shape)
        out["max_abs_diff_stretch"] = float(diff.max())
        out["time_of_max_diff_s"] = float(res.t[j[0]])
        peer_info["max_error_vs_reference"] = float(np.abs(peer_stretch - ref.stretch).max())
        out["ratio_solve"] = peer_info["solve_s"]["median"] / ours["solve_s"]["median"]
        out["ratio_process"] = peer_info["process_s"]["median"] / ours["process_s"]["median"]
        out["ratio_solve_paired"] = _common.summary(solve_pairs) if solve_pairs else None
        out["ratio_process_paired"] = _common.summary(proc_pairs)
    else:
        out["max_abs_diff_stretch"] = None
        out["ratio_solve"] = None
        out["ratio_process_lower_bound"] = cap / ours["process_s"]["median"]
    out["ours"], out["peer"] = ours, peer_info

    if case.get("bar"):
        out["extra"] = bar_extras(case, cap, ref.stretch, tmp)
    return out


#: looser peer tolerances (rtol, atol multiplier) that still meet 1e-3: is the ratio
#: a matter of tolerance?
LOOSER = [(1e-3, 1.0), (1e-3, 10.0), (1e-2, 100.0)]


def bar_extras(case: dict, cap: float, ref_stretch: np.ndarray, tmp: Path) -> dict:
    """The bar case also via the CLI, with the peer's BLAS defaults and looser tolerances."""
    extra: dict = {}
    extra["peer_looser_tolerances"] = rows = []
    for rtol, scale in LOOSER:
        npz = tmp / "loose.npz"
        args = [*_args(case), "--rtol", str(rtol), "--atol-scale", str(scale), "--out", str(npz)]
        r = _common.run_process([PY, str(HERE / "naive.py"), *args], cap)
        if r["timed_out"]:
            rows.append({"rtol": rtol, "atol_scale": scale, "capped": True})
            continue
        with np.load(npz) as z:
            rows.append(
                {
                    "rtol": rtol,
                    "atol_scale": scale,
                    "process_s": r["wall"],
                    "solve_s": float(z["wall"]),
                    "rhs_calls": int(z["rhs_calls"]),
                    "max_error_vs_reference": float(np.abs(z["stretch"] - ref_stretch).max()),
                }
            )
        print(
            f"peer rtol={rtol:g}, atol x{scale:g}: process {_common.seconds(r['wall'])}, "
            f"error {rows[-1]['max_error_vs_reference']:.1e}",
            flush=True,
        )
    cli = Path(PY).with_name("muscle-core")
    if cli.exists():
        t = [
            _common.run_process([str(cli), "simulate", *_args(case), "--json"], cap)["wall"]
            for _ in range(5)
        ]
        extra["ours_cli_process_s"] = _common.summary(t)
        print(f"ours via CLI (--json): {_common.seconds(extra['ours_cli_process_s']['median'])}")
    env = {k: v for k, v in os.environ.items() if k not in _common.BLAS_ENV}
    t = []
    for _ in range(3):
        r = _common.run_process([PY, str(HERE / "naive.py"), *_args(case)], cap, env=env)
        if r["timed_out"]:
            extra["peer_default_blas_capped"] = True
            break
        t.append(r["wall"])
    if t:
        extra["peer_process_default_blas_threads_s"] = _common.summary(t)
        med = extra["peer_process_default_blas_threads_s"]["median"]
        print(f"peer, default BLAS threads: {_common.seconds(med)}")
    return extra


def scipy_methods(segments: int, t_end: float) -> dict:
    chain = Chain(segments=segments, t_end=t_end)
    ref = simulate(chain, rtol=REF_RTOL, atol=REF_ATOL)
    rows = {}
    for method in (m for m in METHODS if m != "auto"):  # auto is a choice between two
        r = simulate(chain, method=method)
        times = _common.timed_runs(lambda m=method: simulate(chain, method=m), 10, warmup=0)
        rows[method] = {
            "name": r.method,
            "success": r.success,
            "steps": r.n_steps,
            "rhs_evaluations": r.n_rhs,
            "jacobian_evaluations": r.n_jac,
            "solve_s": _common.summary(times),
            "max_error_vs_reference": float(np.abs(r.stretch - ref.stretch).max()),
        }
    return {"segments": segments, "t_end": t_end, "methods": rows}


def default_run() -> dict:
    """Bar (ii): the literal ``simulate(Chain())``, median of 30 warm runs."""
    r = simulate(Chain())
    times = _common.timed_runs(lambda: simulate(Chain()), 30, warmup=3)
    med = float(np.median(times))
    return {
        "call": "simulate(Chain())",
        "segments": 17,
        "t_end": 6.0,
        "method": r.method,
        "rhs_evaluations": r.n_rhs,
        "steps": r.n_steps,
        "wall_s": _common.summary(times),
        "bar_s": BAR_DEFAULT_S,
        "passes": med <= BAR_DEFAULT_S,
    }


def report(results: dict) -> str:
    lines = []
    head = [
        "case",
        "ours solve",
        "peer solve",
        "ratio",
        "ours proc",
        "peer proc",
        "ratio",
        "rhs ours",
        "rhs peer (nfev)",
        "max |dλ|",
        "err ours",
        "err peer",
    ]
    rows = []
    for c in results["cases"]:
        o, p = c["ours"], c["peer"]
        if p["capped"]:
            rows.append(
                [
                    c["label"],
                    _common.seconds(o["solve_s"]["median"]),
                    f"> {p['cap_s']:.0f} s (cap)",
                    "-",
                    _common.seconds(o["process_s"]["median"]),
                    f"> {p['cap_s']:.0f} s (cap)",
                    f"> {c['ratio_process_lower_bound']:.0f}x",
                    o["rhs_evaluations"],
                    "-",
                    "-",
                    o["max_error_vs_reference"],
                    "-",
                ]
            )
            continue
        mark = "" if p["solve_s_source"].startswith("in-process") else "*"
        rows.append(
            [
                c["label"],
                _common.seconds(o["solve_s"]["median"]),
                _common.seconds(p["solve_s"]["median"]) + mark,
                f"{c['ratio_solve']:.1f}x",
                _common.seconds(o["process_s"]["median"]),
                _common.seconds(p["process_s"]["median"]),
                f"{c['ratio_process']:.1f}x",
                o["rhs_evaluations"],
                f"{p['rhs_calls']} ({p['nfev']})",
                c["max_abs_diff_stretch"],
                o["max_error_vs_reference"],
                p["max_error_vs_reference"],
            ]
        )
    lines.append(_common.table(head, rows))
    lines.append(
        "rhs peer: every call, finite-difference Jacobian columns included (scipy's nfev "
        "excludes them). err: max |stretch - reference| (CVODE rtol 1e-9, atol 1e-11). "
        "* fresh-process solve time."
    )
    bar = next((c for c in results["cases"] if "extra" in c), None)
    if bar:
        ex = bar["extra"]
        lines.append(f"\nBar case ({bar['label']}), more views:")
        if "ours_cli_process_s" in ex:
            lines.append(
                "  ours via `muscle-core simulate --json` (whole process): "
                + _common.seconds(ex["ours_cli_process_s"]["median"])
            )
        if "peer_process_default_blas_threads_s" in ex:
            lines.append(
                "  peer whole process with OpenBLAS's default threads: "
                + _common.seconds(ex["peer_process_default_blas_threads_s"]["median"])
                + f" (median of {ex['peer_process_default_blas_threads_s']['runs']})"
            )
        for r in ex["peer_looser_tolerances"]:
            if r.get("capped"):
                lines.append(f"  peer rtol={r['rtol']:g}, atol x{r['atol_scale']:g}: capped")
                continue
            lines.append(
                f"  peer rtol={r['rtol']:g}, atol x{r['atol_scale']:g}: process "
                f"{_common.seconds(r['process_s'])}, solve {_common.seconds(r['solve_s'])}, "
                f"{r['rhs_calls']} rhs calls, error vs reference {r['max_error_vs_reference']:.1e}"
            )
    for key, m in results["methods"].items():
        lines.append(f"\nthe inertial methods with our analytic banded Jacobian, {key}:")
        rows = [
            [
                name,
                v["name"],
                v["success"],
                _common.seconds(v["solve_s"]["median"]),
                v["steps"],
                v["rhs_evaluations"],
                v["jacobian_evaluations"],
                v["max_error_vs_reference"],
            ]
            for name, v in m["methods"].items()
        ]
        lines.append(
            _common.table(
                ["method", "runner", "ok", "solve", "steps", "rhs", "jac", "err vs ref"], rows
            )
        )
    lines.append("\nBars:")
    for b in results["bars"]:
        lines.append(f"  [{'PASS' if b['passes'] else 'FAIL'}] {b['bar']}: {b['measured']}")
    return "\n".join(lines)


def bars(results: dict) -> list[dict]:
    out = []
    bar = next(c for c in results["cases"] if c["label"].endswith("(bar)"))
    if bar["peer"]["capped"]:
        ok = bar["ratio_process_lower_bound"] >= BAR_SPEEDUP
        measured = f"peer capped; whole-process ratio > {bar['ratio_process_lower_bound']:.0f}x"
        equal = None
    else:
        equal = bar["max_abs_diff_stretch"] <= EQUAL_TO
        ok = bar["ratio_process"] >= BAR_SPEEDUP and equal
        measured = (
            f"whole process {bar['ratio_process']:.1f}x "
            f"({_common.seconds(bar['peer']['process_s']['median'])} / "
            f"{_common.seconds(bar['ours']['process_s']['median'])}); solve-only "
            f"{bar['ratio_solve']:.1f}x (paired per round: whole process "
            f"{bar['ratio_process_paired']['median']:.1f}x, solve "
            f"{bar['ratio_solve_paired']['median']:.1f}x); "
            f"max |dλ| {bar['max_abs_diff_stretch']:.1e}"
        )
    out.append(
        {
            "bar": "(i) N=200, 2 s: >= 50x faster than the peer, whole process, answers to 1e-3",
            "passes": bool(ok),
            "answers_equal": equal,
            "measured": measured,
        }
    )
    d = results["default_run"]
    out.append(
        {
            "bar": "(ii) simulate(Chain()) <= 20 ms in-process (median of 30 warm runs)",
            "passes": bool(d["passes"]),
            "measured": f"{d['wall_s']['median'] * 1e3:.1f} ms "
            f"(min {d['wall_s']['min'] * 1e3:.1f}, max {d['wall_s']['max'] * 1e3:.1f})",
        }
    )
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cap", type=float, default=600.0, help="peer wall-time cap per process, s")
    p.add_argument("--skip-1000", action="store_true", help="leave out the N=1000 case")
    a = p.parse_args(argv)
    results: dict = {"machine": _common.machine_info(), "cap_s": a.cap}
    print(f"load average at start: {results['machine']['load_average']}", flush=True)
    results["default_run"] = default_run()
    print(f"simulate(Chain()): {results['default_run']['wall_s']['median'] * 1e3:.1f} ms")
    cases = [c for c in CASES if not (a.skip_1000 and c["segments"] == 1000)]
    with tempfile.TemporaryDirectory() as tmp:
        results["cases"] = [bench_case(c, a.cap, Path(tmp)) for c in cases]
    results["methods"] = {
        "N=17, 6 s": scipy_methods(17, 6.0),
        "N=200, 2 s": scipy_methods(200, 2.0),
    }
    results["bars"] = bars(results)
    results["load_average_end"] = _common.load_average()
    text = report(results)
    print("\n" + text)
    print(
        f"\nload average: start {results['machine']['load_average']}, end "
        f"{results['load_average_end']}"
    )
    print(f"wrote {_common.write_json('solvers', results)}")


if __name__ == "__main__":
    main()
