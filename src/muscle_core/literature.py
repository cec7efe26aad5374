"""``muscle-core campbell2011 --out DIR`` and ``muscle-core heidlauf2017 --out DIR``.

Two published experiments on chains of half-sarcomeres, rerun on our Hill-type chain
(docs/protocols.md, "Reproductions", says what carries over and what cannot):

* Campbell, Hatfield & Campbell 2011 (PLoS Comput Biol 7:e1002156): 50 half-sarcomeres
  with random strength, activated over 1 s, held 1 s, stretched, held. Their result:
  residual force enhancement after the stretch (about 13 % with 20 % strength variation,
  5 % with a 2.1 % standard deviation), none in a single (uniform) half-sarcomere;
  proportional to the stretch, nearly independent of its velocity.
* Heidlauf et al. 2017 (PLoS Comput Biol 13:e1005773, Fig. 10): passive stretch
  1.0 -> 1.05, activation, active stretch to 1.25 at 13.3 % of v_max, hold; initial
  inhomogeneity from varied active or passive properties. Their result: the CoV of
  half-sarcomere lengths grows without the actin-titin interaction and stays small with
  it.

Each writes PNG figures (the matplotlib renderer of :mod:`muscle_core.figures`, offline)
and ``summary.json``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .experiment import Experiment, ExperimentResult, run
from .heterogeneity import Heterogeneity, draw
from .jsonout import dumps
from .measures import force_enhancement, summary
from .muscle import Muscle
from .outputs import writable_dir
from .protocols import builtin
from .titin import critical_chi_at, critical_titin_stiffness

__all__ = ["CAMPBELL_FILES", "HEIDLAUF_FILES", "campbell2011", "heidlauf2017"]

CAMPBELL_FILES = {
    "campbell_force.png": "force after stretch vs isometric, uniform and heterogeneous chains",
    "campbell_stretches.png": "segment stretches of the heterogeneous chain, stretch and isometric",
    "campbell_rfe.png": "force enhancement against stretch size and velocity",
    "summary.json": "the numbers",
}
HEIDLAUF_FILES = {
    "heidlauf_cov.png": "CoV of segment lengths with and without titin, two kinds of variation",
    "heidlauf_force.png": "whole-muscle force of the same runs",
    "heidlauf_stretches.png": "segment stretches without and with titin",
    "titin_map.png": "growth rate over lambda_M x k_T; the k_T and chi_BM that stabilise 1.15",
    "titin_vs_chi.png": "growth rate at lambda_M = 1.15 over chi_BM x k_T, both stabilisers",
    "summary.json": "the numbers",
}


def _saver(out: Path) -> Any:
    """save(figure, name): a PlotData, PlotGrid or matplotlib Figure as ``out/name``."""
    from .figures.mpl import save_png

    def save(obj: Any, name: str) -> None:
        save_png(obj, out / name)

    return save


def _write(out: Path, data: dict[str, Any]) -> None:
    (out / "summary.json").write_text(dumps(data, indent=1) + "\n")


def _rfe(exp: Experiment) -> tuple[dict[str, Any], ExperimentResult, ExperimentResult]:
    res = run(exp)
    fe = force_enhancement(exp, res)
    ref = fe.pop("reference")
    return fe, res, ref


def campbell2011(out_dir: str | Path, *, segments: int = 50, seed: int = 0) -> dict[str, Any]:
    """Rerun Campbell et al. 2011's basic result; write figures and summary.json."""
    from . import protocol_figures as pf

    start = time.perf_counter()
    out = writable_dir(out_dir)
    save = _saver(out)
    proto = builtin("campbell2011")
    mu = Muscle()
    # Campbell's half-sarcomeres are massless and force-balanced: the affine velocity
    # jump (experiment.py) is their response to the motor; the last row is the inertial one
    uniform = Heterogeneity.uniform(segments)
    chains = {
        "uniform": (uniform, 0.0, "affine"),
        "uniform, perturbed 1 %": (uniform, 0.01, "affine"),
        "strength ±10 % (alpha = 0.2)": (
            draw(segments, strength_cov=0.1 / math.sqrt(3.0), seed=seed, distribution="uniform"),
            0.0,
            "affine",
        ),
        "strength SD 2.1 %": (draw(segments, strength_cov=0.021, seed=seed), 0.0, "affine"),
        "uniform, inertial velocity jump": (uniform, 0.0, "inertial"),
    }
    rows, runs, refs = {}, {}, {}
    for label, (het, pert, jump) in chains.items():
        exp = Experiment(proto, mu, segments, het, perturbation=pert, seed=seed, velocity_jump=jump)
        fe, res, ref = _rfe(exp)
        rows[label] = {**summary(res), "residual_force_enhancement": fe}
        runs[label], refs[label] = res, ref
    # Campbell's Figs. 2 and 3: enhancement against stretch velocity and size
    het = chains["strength SD 2.1 %"][0]
    by_size, by_velocity = [], []
    for size in (0.05, 0.10, 0.15, 0.20):
        p = builtin("campbell2011", lambda_end=1.0 + size)
        fe, _, _ = _rfe(Experiment(p, mu, segments, het, velocity_jump="affine"))
        by_size.append({"stretch": size, "enhancement_percent": fe["enhancement_percent"]})
    for v in (0.125, 0.25, 0.5, 1.0):
        p = builtin("campbell2011", velocity=v)
        fe, _, _ = _rfe(Experiment(p, mu, segments, het, velocity_jump="affine"))
        by_velocity.append({"velocity": v, "enhancement_percent": fe["enhancement_percent"]})

    het_label = "strength ±10 % (alpha = 0.2)"
    f1 = pf.plot(
        pf.force_trace_data(
            {
                "heterogeneous, stretch": runs[het_label],
                "heterogeneous, isometric": refs[het_label],
                "uniform, stretch": runs["uniform"],
                "uniform, isometric": refs["uniform"],
            }
        )
    )
    save(f1, "campbell_force.png")
    f2 = pf.panels(
        [
            pf.protocol_trajectory_data(runs[het_label], "stretch-hold, strength ±10 %"),
            pf.protocol_trajectory_data(refs[het_label], "isometric at the final length"),
        ]
    )
    save(f2, "campbell_stretches.png")
    rfe = "RFE (%)"
    size_c = pf.curve_data(
        [r["stretch"] for r in by_size],
        [r["enhancement_percent"] for r in by_size],
        "RFE against stretch size (SD 2.1 %)",
        "stretch size Δλ_M",
        rfe,
    )
    vel_c = pf.curve_data(
        [r["velocity"] for r in by_velocity],
        [r["enhancement_percent"] for r in by_velocity],
        "RFE against stretch velocity (SD 2.1 %)",
        "stretch velocity (1/s)",
        rfe,
    )
    save(
        pf.panels([size_c, vel_c]),
        "campbell_rfe.png",
    )
    result = {
        "paper": "Campbell, Hatfield & Campbell 2011, PLoS Comput Biol 7:e1002156",
        "published": {
            "enhancement_percent_alpha_0.2": 13.0,
            "enhancement_percent_sd_2.1": 5.0,
            "uniform": "none (a single half-sarcomere returns to the isometric force)",
            "size": "proportional to the stretch",
            "velocity": "not strongly dependent",
        },
        "protocol": proto.to_dict(),
        "segments": segments,
        "runs": rows,
        "enhancement_by_stretch": by_size,
        "enhancement_by_velocity": by_velocity,
        "files": CAMPBELL_FILES,
        "wall_seconds": time.perf_counter() - start,
    }
    _write(out, result)
    return result


def heidlauf2017(out_dir: str | Path, *, segments: int = 100, seed: int = 0) -> dict[str, Any]:
    """Rerun Heidlauf et al. 2017's active-stretch experiment (Fig. 10); write figures,
    the titin stability map and summary.json."""
    from . import protocol_figures as pf

    start = time.perf_counter()
    out = writable_dir(out_dir)
    save = _saver(out)
    proto = builtin("heidlauf2017")
    mu = Muscle()
    lam = np.linspace(proto.parameters.get("passive_to", 1.05), proto.lambda_final, 201)
    k_needed = max(critical_titin_stiffness(mu, float(x)) for x in lam)
    k_t = round(1.5 * k_needed, 2)
    # their initial inhomogeneity of half-sarcomere lengths: optimal lengths that differ,
    # started at one length (at rest, every segment would be at one l~ instead and the
    # optimal lengths alone no inhomogeneity; Experiment.initial_displacement)
    variations = {
        "active (strength CoV 5 %)": (draw(segments, strength_cov=0.05, seed=seed), "rest"),
        "length (optimal-length CoV 1 %)": (
            draw(segments, length_cov=0.01, seed=seed),
            "uniform",
        ),
    }
    rows: dict[str, Any] = {}
    runs: dict[str, ExperimentResult] = {}
    for vlabel, (het, begin) in variations.items():
        for tlabel, k in (("without titin", 0.0), (f"titin k_T = {k_t:g}", k_t)):
            # a quasi-static (massless) model in the paper: the affine velocity jump
            exp = Experiment(
                proto,
                mu,
                segments,
                het,
                titin_stiffness=k,
                seed=seed,
                velocity_jump="affine",
                start=begin,
            )
            res = run(exp)
            label = f"{vlabel}, {tlabel}"
            runs[label] = res
            phases = {}
            for name, t_at in (
                ("end of passive stretch", proto.stretch.times[1]),
                ("end of active stretch", proto.stretch.times[-1]),
                ("end of hold", proto.t_end),
            ):
                phases[name] = float(np.interp(t_at, res.t, res.cov))
            rows[label] = {**summary(res), "cov_percent_at": phases}

    save(pf.cov_trace_data(runs), "heidlauf_cov.png")
    save(pf.force_trace_data(runs), "heidlauf_force.png")
    first = next(iter(variations))
    save(
        pf.panels(
            [
                pf.protocol_trajectory_data(runs[f"{first}, without titin"], "without titin"),
                pf.protocol_trajectory_data(
                    runs[f"{first}, titin k_T = {k_t:g}"], f"titin k_T = {k_t:g}"
                ),
            ]
        ),
        "heidlauf_stretches.png",
    )
    tmap = pf.titin_map_data(mu)
    save(tmap, "titin_map.png")
    save(pf.titin_chi_map_data(mu, 1.15), "titin_vs_chi.png")
    result = {
        "paper": "Heidlauf et al. 2017, PLoS Comput Biol 13:e1005773, Fig. 10",
        "published": "CoV of half-sarcomere lengths grows without titin binding, small with it",
        "protocol": proto.to_dict(),
        "segments": segments,
        "titin_stiffness_used": k_t,
        "titin_stiffness_needed_on_stretch": k_needed,
        "runs": rows,
        "titin_vs_chi_at_1.15": {
            "lambda_m": 1.15,
            "titin_stiffness_critical": critical_titin_stiffness(mu, 1.15),
            "chi_bm_critical": critical_chi_at(mu, 1.15),
            "chi_bm_critical_whole_dip": mu.critical_chi().chi,
            "note": "k_T in F0 per unit stretch (eq. T2); chi_BM: the paper's force_hill_plus_bm",
        },
        "files": HEIDLAUF_FILES,
        "wall_seconds": time.perf_counter() - start,
    }
    _write(out, result)
    return result
