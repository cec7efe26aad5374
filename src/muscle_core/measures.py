"""The field's measures of a protocol run (docs/protocols.md, "Measures").

* the whole-muscle force trace F(t): the force on the moving end, as a motor measures it;
* the coefficient of variation of the segment lengths over time, std / mean x 100 %
  (Heidlauf et al. 2017, Fig. 10, bottom);
* residual force enhancement (Campbell et al. 2011; Abbott & Aubert 1952): the force at
  the end of a stretch-hold against the force of an isometric run at the final length
  with the same activation, both at t_end;
* the split: when the sorted stretches first open a gap wider than 0.1, and its size
  (mean long minus mean short stretch) and how many segments are long at the end;
* the state the run ends in, polished to an equilibrium of (E1) and its linear
  stability (equilibria.py), when Newton converges from it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .equilibria import equilibrium, linear_stability
from .experiment import Experiment, ExperimentResult, run
from .protocols import Protocol, Schedule

__all__ = ["force_enhancement", "isometric_reference", "summary"]


def isometric_reference(protocol: Protocol) -> Protocol:
    """The same activation and duration at the final length throughout."""
    return Protocol(
        Schedule.constant(protocol.lambda_final),
        protocol.activation,
        protocol.t_end,
        f"isometric reference of {protocol.name}",
        f"isometric at lambda_M = {protocol.lambda_final:g}, activation as {protocol.name}",
    )


def force_enhancement(
    exp: Experiment, result: ExperimentResult | None = None, **run_kw: Any
) -> dict[str, Any]:
    """Residual force enhancement of a stretch-hold against the isometric run at its final
    length (same chain, activation, perturbation). Raises ValueError if the protocol does
    not end in an active hold after a change of length."""
    window = exp.protocol.stretched_then_held()
    if window is None:
        raise ValueError(
            "residual force enhancement needs a protocol that ends in an active hold after "
            f"a change of length; {exp.protocol.name} does not"
        )
    res = run(exp, **run_kw) if result is None else result
    ref = run(exp.with_protocol(isometric_reference(exp.protocol)), **run_kw)
    f_s, f_i = float(res.muscle_force[-1]), float(ref.muscle_force[-1])
    return {
        "hold_from": window[0],
        "t_end": window[1],
        "lambda_final": exp.protocol.lambda_final,
        "force_after_stretch": f_s,
        "force_isometric": f_i,
        "enhancement": f_s - f_i,
        "enhancement_percent": 100.0 * (f_s - f_i) / f_i if f_i else None,
        "reference_success": ref.success,
        "reference": ref,
    }


def _final_state(res: ExperimentResult) -> dict[str, Any]:
    exp = res.experiment
    moving = float(np.max(np.abs(res.strain_rate[-1] - res.stretch_velocity[-1] / exp.muscle.eps0)))
    try:
        eq = equilibrium(
            exp,
            float(res.lambda_m[-1]),
            activation=float(res.activation[-1]),
            guess=res.stretch[-1],
            attached=None if np.isnan(res.attached[-1, 0]) else res.attached[-1],
        )
    except ValueError as exc:
        return {
            "equilibrium": None,
            "max_relative_strain_rate": moving,
            "note": f"{exc} (the run may not have settled: segments still move at up to "
            f"{moving:.3g} eps0 relative to the muscle)",
        }
    st = linear_stability(eq)
    return {
        "equilibrium": True,
        "max_relative_strain_rate": moving,
        "distance": float(np.max(np.abs(eq.stretch - res.stretch[-1]))),
        "tension": eq.tension,
        "stable": st.stable,
        "growth_rate": st.growth_rate,
        "method": st.method,
    }


def summary(res: ExperimentResult, enhancement: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every measure of one run as plain numbers (JSON-ready)."""
    exp = res.experiment
    cov = res.cov
    force = res.muscle_force
    out: dict[str, Any] = {
        "protocol": exp.protocol.to_dict(),
        "segments": exp.segments,
        "heterogeneity": None if exp.heterogeneity is None else exp.heterogeneity.summary(),
        "titin_stiffness": exp.titin_stiffness,
        "damping": exp.damping,
        "velocity_jump": exp.velocity_jump,
        "start": exp.start,
        "force_final": float(force[-1]),
        "force_peak": float(force.max()),
        "force_peak_time": float(res.t[int(np.argmax(force))]),
        "cov_initial_percent": float(cov[0]),
        "cov_max_percent": float(cov.max()),
        "cov_final_percent": float(cov[-1]),
        "split": res.split(),
        "titin_unloaded_min": res.titin_unloaded_min,
        "final_state": _final_state(res) if res.success else None,
        "solver": res.solver_info(),
    }
    if enhancement is not None:
        out["residual_force_enhancement"] = {
            k: v for k, v in enhancement.items() if k != "reference"
        }
    return out
