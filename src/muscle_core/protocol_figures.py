"""Figures of protocol runs, in the PlotData pattern of :mod:`muscle_core.figures`.

Data functions return a :class:`~muscle_core.figures.PlotData` with a fixed set of
layers, drawn by their specs (:mod:`muscle_core.figures.protocols`) with either
renderer: :func:`plot` and :func:`panels` give the offline matplotlib figure. Up to
:data:`MAX_RUNS` runs share one figure (layers ``run0`` .. ``run3``, empty when unused);
their labels are in ``extra["labels"]`` and in the legend of the data's own spec.

* :func:`force_trace_data`: whole-muscle force F(t) of each run (N);
* :func:`cov_trace_data`: coefficient of variation of the segment lengths (%);
* :func:`protocol_trajectory_data`: l_i(t) of every segment of one run, with lambda_M(t);
* :func:`titin_map_data`: growth rate over lambda_M x k_T with the critical k_T (T2);
* :func:`titin_chi_map_data`: the same at one lambda_M over chi_BM x k_T;
* :func:`curve_data`: one measured curve (the enhancement against stretch size or speed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .experiment import ExperimentResult
from .figures import MAP_LIMIT, MAP_SCALE, PlotData, PlotGrid, spec_of
from .figures.protocols import (
    MAX_RUNS,
    RUN_LAYERS,
    TRAJECTORY_LAYERS,
    curve_spec,
    runs_spec,
    titin_map_spec,
)
from .figures.spec import nan_joined
from .muscle import Muscle
from .titin import (
    critical_chi_at,
    critical_titin_stiffness,
    titin_chi_map,
    titin_stability_map,
)

__all__ = [
    "MAX_RUNS",
    "RUN_LAYERS",
    "TRAJECTORY_LAYERS",
    "cov_trace_data",
    "curve_data",
    "force_trace_data",
    "panels",
    "plot",
    "protocol_trajectory_data",
    "titin_chi_map_data",
    "titin_map_data",
]


def _runs_data(
    kind: str, runs: Mapping[str, ExperimentResult], column: str, title: str
) -> PlotData:
    if not 1 <= len(runs) <= MAX_RUNS:
        raise ValueError(f"runs must name 1 to {MAX_RUNS} results; got {len(runs)}")
    layers: dict[str, Any] = {name: {"t": np.zeros(0), column: np.zeros(0)} for name in RUN_LAYERS}
    lo, hi, t_end = np.inf, -np.inf, 0.0
    for name, res in zip(RUN_LAYERS, runs.values(), strict=False):
        y = res.muscle_force if column == "force" else res.cov
        layers[name] = {"t": res.t, column: y}
        fin = y[np.isfinite(y)]
        if fin.size:
            lo, hi = min(lo, float(fin.min())), max(hi, float(fin.max()))
        t_end = max(t_end, float(res.t[-1]) if res.t.size else 0.0)
    if not np.isfinite(lo):
        lo, hi = 0.0, 1.0
    pad = max(0.05 * (hi - lo), 1e-6)
    labels = list(runs)
    return PlotData(
        kind,
        layers,
        title,
        (0.0, t_end or 1.0),
        (min(lo - pad, 0.0) if column == "cov" else lo - pad, hi + pad),
        extra={"labels": labels},
        spec=runs_spec(kind, labels),
    )


def force_trace_data(runs: Mapping[str, ExperimentResult]) -> PlotData:
    """Whole-muscle force F(t) (the force on the moving end), one layer per run."""
    return _runs_data("force_trace", runs, "force", "Whole-muscle force")


def cov_trace_data(runs: Mapping[str, ExperimentResult]) -> PlotData:
    """CoV of segment lengths (std / mean x 100 %) against time, one layer per run."""
    return _runs_data("cov_trace", runs, "cov", "CoV of the segment lengths")


def protocol_trajectory_data(result: ExperimentResult, title: str | None = None) -> PlotData:
    """l_i(t) of every segment (8 colour bins by final stretch) and lambda_M(t) dashed."""
    lam, t = result.stretch, result.t
    n_bins = min(8, lam.shape[1])
    groups = np.array_split(np.argsort(lam[-1], kind="stable"), n_bins)
    layers: dict[str, Any] = {
        name: {"t": np.zeros(0), "stretch": np.zeros(0)} for name in TRAJECTORY_LAYERS
    }
    for k, members in enumerate(groups):
        slot = round(k * 7 / max(n_bins - 1, 1))
        tt, yy = nan_joined(t, lam[:, members])
        layers[f"bin{slot}"] = {"t": tt, "stretch": yy}
    layers["lambda_m"] = {"t": t, "stretch": result.lambda_m}
    fin = lam[np.isfinite(lam)]
    lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 2.0)
    pad = max(0.05 * (hi - lo), 1e-3)
    exp = result.experiment
    default = (
        f"{exp.protocol.name}: N = {exp.segments}, k_T = {exp.titin_stiffness:g}\n(dashed: λ_M)"
    )
    return PlotData(
        "protocol_trajectories",
        layers,
        title or default,
        (0.0, float(t[-1]) if t.size else 1.0),
        (lo - pad, hi + pad),
    )


def titin_map_data(
    muscle: Muscle,
    lambda_m: ArrayLike | None = None,
    stiffness: ArrayLike | None = None,
    *,
    segments: int = 17,
    marked: float = 1.15,
) -> PlotData:
    """Growth rate of the uniform chain over lambda_M x k_T (titin bound at lambda_M),
    the critical k_T(lambda_M) of (T2), and the k_T and chi_BM that stabilise ``marked``."""
    lam = np.linspace(0.8, 1.5, 141) if lambda_m is None else np.asarray(lambda_m, float)
    kt = np.linspace(0.0, 3.0, 121) if stiffness is None else np.asarray(stiffness, float)
    m = titin_stability_map(muscle, lam, kt, segments=segments)
    g = m["growth_rate"]
    shown = np.arcsinh(g / MAP_SCALE)
    lim = float(np.arcsinh(MAP_LIMIT / MAP_SCALE))
    crit = np.array([critical_titin_stiffness(muscle, x) for x in lam])
    k_star = critical_titin_stiffness(muscle, marked)
    chi_star = critical_chi_at(muscle, marked)
    dx, dy = (
        (lam[1] - lam[0]) / 2 if lam.size > 1 else 0.01,
        (kt[1] - kt[0]) / 2 if kt.size > 1 else 0.01,
    )
    layers: dict[str, Any] = {
        "growth": {
            "image": [shown],
            "x": np.array([lam[0] - dx]),
            "y": np.array([kt[0] - dy]),
            "dw": np.array([lam[-1] - lam[0] + 2 * dx]),
            "dh": np.array([kt[-1] - kt[0] + 2 * dy]),
        },
        "critical": {"lambda_m": lam, "kt": np.where(crit > 0, crit, np.nan)},
        "marked": {"lambda_m": np.array([marked]), "kt": np.array([k_star])},
    }
    # lines short enough for the dashboard's narrowest column (a title does not wrap)
    title = (
        "Titin stabiliser: growth rate over\n"
        f"λ_M x k_T (χ_BM = {muscle.chi_bm:g}, N = {segments});\n"
        f"λ_M = {marked:g} needs k_T > {k_star:.3g} F0,\n"
        f"or χ_BM > {chi_star:.3g} without titin"
    )
    return PlotData(
        "titin_map",
        layers,
        title,
        (float(lam[0] - dx), float(lam[-1] + dx)),
        (float(kt[0] - dy), float(kt[-1] + dy)),
        clim=(-lim, lim),
        extra={"critical_kt": k_star, "critical_chi": chi_star, "growth_rate": g},
    )


def titin_chi_map_data(
    muscle: Muscle,
    lambda_m: float = 1.15,
    chi_bm: ArrayLike | None = None,
    stiffness: ArrayLike | None = None,
    *,
    segments: int = 17,
) -> PlotData:
    """Growth rate at one lambda_M over chi_BM x k_T: base material against titin, with
    the boundary k_T(chi_BM) of (T2) (layers as :func:`titin_map_data`; the marker is
    at the k_T that stabilises lambda_M alone, chi_BM = 0)."""
    chi = np.linspace(0.0, 0.0015, 61) if chi_bm is None else np.asarray(chi_bm, float)
    kt = np.linspace(0.0, 2.0, 81) if stiffness is None else np.asarray(stiffness, float)
    m = titin_chi_map(muscle, lambda_m, chi, kt, segments=segments)
    lim = float(np.arcsinh(MAP_LIMIT / MAP_SCALE))
    dx = (chi[1] - chi[0]) / 2 if chi.size > 1 else 1e-5
    dy = (kt[1] - kt[0]) / 2 if kt.size > 1 else 0.01
    k_star = critical_titin_stiffness(muscle.with_(chi_bm=0.0), lambda_m)
    chi_star = critical_chi_at(muscle, lambda_m)
    layers: dict[str, Any] = {
        "growth": {
            "image": [np.arcsinh(m["growth_rate"] / MAP_SCALE)],
            "x": np.array([chi[0] - dx]),
            "y": np.array([kt[0] - dy]),
            "dw": np.array([chi[-1] - chi[0] + 2 * dx]),
            "dh": np.array([kt[-1] - kt[0] + 2 * dy]),
        },
        "critical": {"lambda_m": chi, "kt": m["boundary"]},
        "marked": {"lambda_m": np.array([0.0, chi_star]), "kt": np.array([k_star, 0.0])},
    }
    return PlotData(
        "titin_map",
        layers,
        f"λ_M = {lambda_m:g}: titin k_T against base material χ_BM (N = {segments});\n"
        f"stable above the line: k_T > {k_star:.3g} alone, or χ_BM > {chi_star:.3g} alone",
        (float(chi[0] - dx), float(chi[-1] + dx)),
        (float(kt[0] - dy), float(kt[-1] + dy)),
        clim=(-lim, lim),
        extra={"xdim": "chi", "critical_kt": k_star, "critical_chi": chi_star},
        spec=titin_map_spec("χ_BM: base-material fraction"),
    )


def curve_data(x: ArrayLike, y: ArrayLike, title: str, xlabel: str, ylabel: str) -> PlotData:
    """One measured curve y(x) with its points (layer ``curve``)."""
    xs, ys = np.asarray(x, float), np.asarray(y, float)
    fin = ys[np.isfinite(ys)]
    lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 1.0)
    pad = max(0.08 * (hi - lo), 0.05 * max(abs(hi), 1e-6))
    span = float(xs.max() - xs.min()) if xs.size > 1 else 1.0
    return PlotData(
        "curve",
        {"curve": {"x": xs, "y": ys}},
        title,
        (float(xs.min()) - 0.05 * span, float(xs.max()) + 0.05 * span) if xs.size else (0, 1),
        (lo - pad, hi + pad),
        spec=curve_spec(xlabel, ylabel),
    )


def plot(data: PlotData) -> Any:
    """A PlotData of this module as an offline matplotlib Figure (its spec checked)."""
    from .figures import mpl

    spec_of(data)
    return mpl.render(data)


def panels(items: Sequence[PlotData], cols: int = 2, title: str | None = None) -> PlotGrid:
    """Several figures side by side (offline: :func:`muscle_core.figures.mpl.save_png`)."""
    for d in items:
        spec_of(d)
    return PlotGrid(tuple(items), cols, title)
