"""``muscle-core reproduce --out DIR``: every figure of the paper, and the numbers behind it.

Writes ``fig1a.png``, ``fig1b.png``, ``fig3.png``, ``fig5a.png``, ``fig5b.png``,
``fig6.png``, ``fig7.png``, ``spectrum.png`` and ``summary.json`` into DIR. The plots are
the figures of :mod:`muscle_core.figures` (the dashboard's), drawn offline by its
matplotlib renderer (Agg, no display needed). Settings are the paper's cases of
:mod:`muscle_core.paper` with the default run length.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .chain import Chain
from .continuum import convergence_study
from .jsonout import dumps, finite
from .measurement import FLOOR_FACTOR, growth_fit
from .muscle import Muscle
from .outputs import writable_dir
from .paper import FIG5B_CHIS, FIG7_CHIS, FIG7_LAMBDA, PAPER_LAMBDAS, STABILISED_CHI
from .results import SimulationResult, simulate
from .stability import (
    damped_spectrum,
    predicted_window_rate,
    report,
    undamped_spectrum,
    verdict,
)

# the paper's cases live in muscle_core.paper; their names stay importable from here
__all__ = ["FIG5B_CHIS", "FIG7_CHIS", "FILES", "PAPER_LAMBDAS", "STABILISED_CHI", "reproduce"]

FILES = {
    "fig1a.png": "Fig. 1a: active and passive force-length curves, ascending/descending limbs",
    "fig1b.png": "Fig. 1b: total force-length curve (chi_BM = 0) with its dip",
    "fig3.png": "Fig. 3: stretches against time, Hill only, lambda_M = 0.85, 1.15, 1.45",
    "fig5a.png": "Fig. 5a: forces of the stabilised model, chi_BM = 0.0015",
    "fig5b.png": "Fig. 5b: total force-length curve for several chi_BM",
    "fig6.png": "Fig. 6: as Fig. 3 with chi_BM = 0.0015",
    "fig7.png": "Fig. 7: lambda_M = 1.15 for several chi_BM",
    "spectrum.png": "Appendix A: the paper's undamped spectrum against the damped one",
    "summary.json": "the numbers behind every figure",
}

_DPI = 120


def _intervals(ivs: Iterable[tuple[float, float]]) -> list[list[float]]:
    return [[float(a), float(b)] for a, b in ivs]


def _on_or_above_one(ivs: Iterable[tuple[float, float]]) -> list[list[float]]:
    """The parts of dip intervals on l >= 1: the parts that chi_BM can remove."""
    return [[max(float(a), 1.0), float(b)] for a, b in ivs if b > 1.0 + 1e-9]


def _curve_summary(mu: Muscle) -> dict[str, Any]:
    dips = mu.dips()
    widest = mu.dip()
    lo, _hi = mu.family.domain
    out: dict[str, Any] = {
        "chi_bm": mu.chi_bm,
        "curves": mu.curves,
        "dips": _intervals(dips),
        "dip": list(widest) if widest else None,
        "dips_on_l_ge_1": _on_or_above_one(dips),
        "has_dip_on_l_ge_1": bool(_on_or_above_one(dips)),
        "slopes": {f"{lam:g}": float(mu.stiffness(lam)) / mu.f0 for lam in PAPER_LAMBDAS},
    }
    if any(abs(a - lo) < 1e-12 for a, _b in dips):
        out["note"] = (
            f"a dip starts at the lower edge l = {lo:g} of the {mu.curves} curves' domain: "
            "an edge artefact of the published active-curve fit (reference/curves.json)"
        )
    return out


def _critical_summary(mu: Muscle) -> dict[str, Any]:
    crit = mu.critical_chi()
    return {
        "chi_critical": crit.chi,
        "chi_critical_stretch": crit.stretch,
        "unremovable_dips": _intervals(crit.unremovable),
        "removes_every_dip": crit.removes_every_dip,
    }


#: one stretch in each strip where the published sfu active curve is negative
NEGATIVE_DAMPING_LAMBDAS = (0.42, 1.70)
#: the strips' runs saturate within 0.1 s; a short run shows it (each step resolves an
#: oscillation near 400 Hz, so a 6-s run costs 200k steps)
NEGATIVE_DAMPING_T_END = 0.5
NEGATIVE_DAMPING_NOTE = (
    "where a F_A < 0 the damping dF/de is negative: the uniform state is linearly "
    "unstable, oscillatory (the top mode's roots are complex with positive real part), "
    "however the curve slopes. The run grows at first, but the negative damping acts "
    "only while the strain rates stay on the sloped part of F_V: F_V is flat beyond "
    "e = 0.75 and below e = -1.2, so the energy fed in per cycle saturates and the "
    "chain settles into a bounded oscillation (state 'oscillates') instead of splitting "
    "or settling. Neither verdict calls it stable: the linear one is about "
    "infinitesimal perturbations, the run's about this one."
)

#: a spread_final below this many floors is re-measured at RESOLVE_RTOL (within 100
#: floors a spread is accurate to about 1 %, measured; within 10 it is the floor itself)
_NEAR_FLOOR = FLOOR_FACTOR
#: the tolerance that re-measures it (floor 1e-15 at a = 0.01, below the stretches' ulp)
RESOLVE_RTOL = 1e-12


def _spread_final(res: SimulationResult) -> dict[str, Any]:
    """spread_final with its floor; near the floor, re-measured at RESOLVE_RTOL."""
    final, floor = float(res.spread[-1]), float(res.spread_floor)
    out: dict[str, Any] = {
        "spread_final": final,
        "spread_floor": floor,
        "spread_final_at_floor": final <= 10.0 * floor,
    }
    if final <= _NEAR_FLOOR * floor:
        tight = simulate(res.chain, rtol=RESOLVE_RTOL)
        # the stretches store lambda_M + d: a few ulp of lambda_M is the last floor
        tight_floor = max(float(tight.spread_floor), 8 * float(np.spacing(res.chain.lambda_m)))
        value = float(tight.spread[-1])
        resolved = value > _NEAR_FLOOR * tight_floor
        out["spread_final_resolved"] = value if resolved else None
        out["spread_final_resolved_floor"] = tight_floor
        head = (
            "spread_final is the solver's floor, an upper bound"
            if out["spread_final_at_floor"]
            else "spread_final is within 100 floors (about 1 % accurate)"
        )
        tail = f"{value:.3g}" if resolved else f"below {_NEAR_FLOOR * tight_floor:.2g}"
        out["spread_final_note"] = f"{head}; at rtol {RESOLVE_RTOL:g} it is {tail}"
    return out


def _run_summary(res: SimulationResult) -> dict[str, Any]:
    chain = res.chain
    rep = report(chain)
    ver = verdict(res)
    fit = growth_fit(res)
    dips = chain.muscle.dips()
    final = res.stretch_final
    return {
        "lambda_m": chain.lambda_m,
        "chi_bm": chain.muscle.chi_bm,
        "slope_at_lambda_m": rep.slope,
        "lambda_m_in_dip": any(a < chain.lambda_m < b for a, b in dips),
        "stable_predicted": rep.stable,
        "growth_rate_predicted": rep.growth_rate_predicted,
        "growth_rate_undamped": rep.growth_rate_undamped,
        "growth_rate_bounds": list(rep.growth_rate_bounds),
        "growth_rate_measured": finite(fit.rate),
        "growth_rate_window": fit.as_dict(),
        "growth_rate_predicted_window": finite(predicted_window_rate(res, fit)),
        "stable": ver.stable,
        "state": ver.state,
        "split": ver.split,
        "time_to_split": ver.time_to_split,
        "prediction_agrees": rep.stable == ver.stable,
        "spread_initial": float(res.spread[0]),
        **_spread_final(res),
        "stretch_final": [float(x) for x in final],
        "stretch_final_range": [float(final.min()), float(final.max())],
        "solver": res.solver_info(),
    }


def _panel_title(res: SimulationResult, *, by: str) -> str:
    from .figures.spec import setting  # the figures' own form of a setting

    chain = res.chain
    ver = verdict(res)
    if ver.split:
        state = f"split at t = {ver.time_to_split:.2f} s"
    else:
        state = {"settles": "stable", "oscillates": "oscillates"}.get(
            ver.state, "unstable (slow growth)"
        )
    if by == "lambda":
        return f"λ_M = {setting(chain.lambda_m)}: {state}"
    dips = _on_or_above_one(chain.muscle.dips())
    lam = chain.lambda_m
    if not dips:
        where = "no dip"
    elif any(a < lam < b for a, b in dips):
        where = f"λ_M in dip {dips[0][0]:.3f}\u2013{dips[0][1]:.3f}"
    else:
        where = f"dip {dips[0][0]:.3f}\u2013{dips[0][1]:.3f}, λ_M outside"
    return f"χ_BM = {setting(chain.muscle.chi_bm)}: {state}\n({where})"


def _spectrum_summary(chain: Chain) -> dict[str, Any]:
    und = undamped_spectrum(chain)
    dam = damped_spectrum(chain)
    rep = report(chain)
    return {
        "lambda_m": chain.lambda_m,
        "segments": chain.segments,
        "eigenvalues_per_spectrum": int(und.size),
        "max_real_undamped": float(und.real.max()),
        "max_real_damped": float(dam.real.max()),
        "slowest_damped": float(dam.real[np.argmin(np.abs(dam.real))]),
        "fastest_damped": float(dam.real[np.argmax(np.abs(dam.real))]),
        "stable": rep.stable,
        "note": (
            "undamped: the paper's appendix (force-velocity term dropped) with the square "
            "root restored; damped: with dF/de, whose positive root is the growth rate a run "
            "shows"
        ),
    }


def reproduce(out_dir: str | Path, *, progress: bool = True) -> dict[str, Any]:
    """Write every figure of the paper and ``summary.json`` into ``out_dir``; return the summary.

    ``progress`` shows a tqdm bar on stderr. Raises ValueError if ``out_dir`` cannot be
    created or written.
    """
    from tqdm import tqdm

    start = time.perf_counter()
    out = writable_dir(out_dir)

    os.environ.setdefault("MPLBACKEND", "Agg")
    from . import figures as fig
    from .figures import mpl
    from .figures.spec import setting

    hill = Muscle()  # the paper's muscle, Hill model only
    stabilised = hill.with_(chi_bm=STABILISED_CHI)
    runs: dict[tuple[float, float], SimulationResult] = {}

    def run(chi: float, lam: float) -> SimulationResult:
        key = (chi, lam)
        if key not in runs:
            runs[key] = simulate(Chain(hill.with_(chi_bm=chi), lambda_m=lam))
        return runs[key]

    def save(obj: Any, name: str, title: str | None = None) -> None:
        if isinstance(obj, fig.PlotGrid):
            obj = mpl.render_grid(obj, title)
        mpl.save_png(obj, out / name, dpi=_DPI)

    summary: dict[str, Any] = {
        "paper": "On the dynamical stability of skeletal muscle (Almonacid, Nigam, Wakeling)",
        "muscle": {
            **{k: v for k, v in hill.param.values().items() if k not in ("name", "chi_bm")},
            "re_msk": hill.re_msk,
            "mass_kg": hill.mass,
        },
        "settings": {
            **{
                k: v
                for k, v in Chain(hill).param.values().items()
                if k not in ("name", "muscle", "lambda_m")
            },
            "method": "cvode",
            "lambda_m": list(PAPER_LAMBDAS),
        },
    }

    def fig1a() -> None:
        save(fig.force_length_limbs(hill), "fig1a.png")
        lam = np.linspace(*hill.family.domain, 20001)
        active = hill.static_curve(lam).active
        summary["fig1a"] = {
            "ascending_limb": [hill.family.domain[0], 1.0],
            "descending_limb": [1.0, hill.family.domain[1]],
            "active_peak_stretch": float(lam[np.argmax(active)]),
            "active_at_1": float(hill.static_curve(np.array([1.0])).active[0]),
        }

    def fig1b() -> None:
        save(fig.force_length_data(hill, lambda_m=PAPER_LAMBDAS[1]), "fig1b.png")
        summary["fig1b"] = {**_curve_summary(hill), **_critical_summary(hill)}

    def fig5a() -> None:
        save(fig.force_length_data(stabilised), "fig5a.png")
        summary["fig5a"] = {**_curve_summary(stabilised), **_critical_summary(stabilised)}

    def fig5b() -> None:
        save(fig.total_for_chis(hill, FIG5B_CHIS), "fig5b.png")
        summary["fig5b"] = {
            "chi_critical": hill.critical_chi().chi,
            "curves": [
                {
                    "chi_bm": c,
                    "dips_on_l_ge_1": _on_or_above_one(hill.with_(chi_bm=c).dips()),
                    "has_dip_on_l_ge_1": bool(_on_or_above_one(hill.with_(chi_bm=c).dips())),
                }
                for c in FIG5B_CHIS
            ],
        }

    def panels(name: str, chi: float, title: str) -> None:
        results = {
            _panel_title(r, by="lambda"): r for r in (run(chi, lam) for lam in PAPER_LAMBDAS)
        }
        save(fig.stretch_panels(results), name, title)
        summary[Path(name).stem] = {
            "chi_bm": chi,
            "runs": {f"{r.chain.lambda_m:g}": _run_summary(r) for r in results.values()},
        }

    def fig3() -> None:
        panels("fig3.png", 0.0, "Fig. 3: Hill only (χ_BM = 0), N = 17")

    def fig6() -> None:
        panels("fig6.png", STABILISED_CHI, f"Fig. 6: with base material, χ_BM = {STABILISED_CHI}")

    def fig7() -> None:
        lam = FIG7_LAMBDA
        results = {_panel_title(run(c, lam), by="chi"): run(c, lam) for c in FIG7_CHIS}
        title = f"Fig. 7: λ_M = {setting(lam)}, several χ_BM"
        save(fig.stretch_panels(results), "fig7.png", title)
        rows = []
        for c in FIG7_CHIS:
            s = _run_summary(run(c, lam))
            dips = _on_or_above_one(hill.with_(chi_bm=c).dips())
            rows.append({**s, "dips_on_l_ge_1": dips, "has_dip_on_l_ge_1": bool(dips)})
        no_dip = [r for r in rows if not r["has_dip_on_l_ge_1"]]
        summary["fig7"] = {
            "lambda_m": lam,
            "chi_critical": hill.critical_chi().chi,
            "runs": rows,
            "claim": {
                "paper": "stable whenever chi_BM yields a force-length curve without a dip",
                "no_dip_implies_stable": all(r["stable"] for r in no_dip),
                "stable_exactly_when_no_dip": all(
                    r["stable"] == (not r["has_dip_on_l_ge_1"]) for r in rows
                ),
                "stable_exactly_when_lambda_m_outside_dip": all(
                    r["stable"] == (not r["lambda_m_in_dip"]) for r in rows
                ),
                "stable_exactly_when_slope_positive": all(
                    r["stable"] == (r["slope_at_lambda_m"] > 0) for r in rows
                ),
                "note": (
                    "no dip on l >= 1 guarantees stability at every lambda_M; below the "
                    "critical chi_BM what decides is whether lambda_M still lies in the "
                    "shrinking dip, i.e. the sign of dF/dl at lambda_M"
                ),
            },
        }

    def spectrum_fig() -> None:
        chains = [Chain(hill, lambda_m=lam) for lam in PAPER_LAMBDAS]
        grid = fig.PlotGrid(tuple(fig.spectrum_data(c) for c in chains), cols=3)
        save(grid, "spectrum.png", "Eigenvalues of the linearised chain (χ_BM = 0, N = 17)")
        summary["spectrum"] = {f"{c.lambda_m:g}": _spectrum_summary(c) for c in chains}

    def claim1() -> None:
        # Claim 1 has no figure in the paper; its number is the measured order
        study = convergence_study(hill)
        summary["claim1"] = {
            "what": "moving-end chain, end load lowered 10 % over 0.5 s, u_N at t = 1 s",
            "segments": study.segments,
            "end_displacement_m": study.end_displacement,
            "differences_m": study.differences,
            "orders": study.orders,
            "order": study.order,
            "rtol": study.rtol,
            "orders_at_10x_rtol": list(study.orders_looser),
            "tolerance_change": study.tolerance_change,
            "solver_error_over_smallest_difference": study.solver_error,
            "note": (
                "rtol is chosen from a first pass's smallest difference; the orders moved "
                "by tolerance_change between rtol and 10 x rtol"
            ),
        }

    def negative_damping() -> None:
        # the published sfu active curve dips below zero on two strips: negative damping
        runs = {}
        for lam in NEGATIVE_DAMPING_LAMBDAS:
            res = simulate(Chain(hill, lambda_m=lam, t_end=NEGATIVE_DAMPING_T_END))
            rep, ver, s = report(res.chain), verdict(res), res.spread
            runs[f"{lam:g}"] = {
                "linear_growth_rate": rep.growth_rate_predicted,
                "linear_oscillatory": rep.oscillatory,
                "stable_predicted": rep.stable,
                "slope_at_lambda_m": rep.slope,
                "damping": float(hill.damping(lam)) / hill.eps0,
                "state": ver.state,
                "stable": ver.stable,
                "prediction_agrees": rep.stable == ver.stable,
                "spread_max_over_initial": float(s.max() / s[0]),
                "spread_final_over_initial": float(s[-1] / s[0]),
                "strain_rate_max": float(np.nanmax(np.abs(res.strain_rate))),
                "t_end": NEGATIVE_DAMPING_T_END,
                "solver": res.solver_info(),
            }
        summary["negative_damping"] = {
            "strips": _intervals(hill.negative_damping()),
            "runs": runs,
            "note": NEGATIVE_DAMPING_NOTE,
        }

    tasks: list[tuple[str, Callable[[], None]]] = [
        ("fig1a", fig1a),
        ("fig1b", fig1b),
        ("fig5a", fig5a),
        ("fig5b", fig5b),
        ("fig3", fig3),
        ("fig6", fig6),
        ("fig7", fig7),
        ("spectrum", spectrum_fig),
        ("claim1", claim1),
        ("negative_damping", negative_damping),
    ]
    with tqdm(
        total=len(tasks) + 1, desc="reproduce", unit="fig", file=sys.stderr, disable=not progress
    ) as bar:
        for name, task in tasks:
            bar.set_postfix_str(name)
            task()
            bar.update()
        bar.set_postfix_str("summary.json")
        summary["files"] = FILES
        summary["out_dir"] = str(out.resolve())
        summary["wall_seconds"] = time.perf_counter() - start
        (out / "summary.json").write_text(dumps(summary, indent=1) + "\n")
        bar.update()
    return summary
