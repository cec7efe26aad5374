"""Specs of the protocol figures (their data: :mod:`muscle_core.protocol_figures`).

* ``force_trace`` / ``cov_trace``: up to :data:`MAX_RUNS` runs against time (layers
  ``run0`` .. ``run3``, empty when unused); their legend labels depend on the runs, so
  the data carries its own spec (:func:`runs_spec`);
* ``protocol_trajectories``: l_i(t) in 8 colour bins and lambda_M(t) dashed;
* ``titin_map``: a growth-rate image with the critical k_T line and the stabiliser's
  marker, over lambda_M or chi_BM (:func:`titin_map_spec`);
* ``curve``: one measured curve with its points (:func:`curve_spec`).
"""

from __future__ import annotations

from collections.abc import Sequence

from .spec import Axis, ColorBar, FigureSpec, Image, Line, Scatter, register
from .style import RDBU_R, VIRIDIS_BINS

__all__ = [
    "MAX_RUNS",
    "PROTOCOL_TRAJECTORIES",
    "RUN_LAYERS",
    "TITIN_MAP",
    "TITIN_MAP_LAYERS",
    "TRAJECTORY_LAYERS",
    "curve_spec",
    "runs_spec",
    "titin_map_spec",
]

MAX_RUNS = 4
RUN_LAYERS = tuple(f"run{k}" for k in range(MAX_RUNS))
RUN_COLOURS = ("#c0392b", "#1f5fbf", "#2e8b57", "#7d3c98")
TRAJECTORY_LAYERS = (*(f"bin{k}" for k in range(len(VIRIDIS_BINS))), "lambda_m")
TITIN_MAP_LAYERS = ("growth", "critical", "marked")

#: offline sizes, inches: the run traces (legend below, two columns) and the titin maps
RUNS_INCHES = (9.0, 5.5)
MAP_INCHES = (8.0, 5.2)
_AXES = {
    "force_trace": ("force", "muscle force F (N)"),
    "cov_trace": ("cov", "CoV of segment lengths (%)"),
}


def runs_spec(kind: str, labels: Sequence[str] = ()) -> FigureSpec:
    """The spec of a ``force_trace`` or ``cov_trace`` figure; ``labels``: the runs'."""
    column, ylabel = _AXES[kind]
    names = list(labels) + [None] * MAX_RUNS
    return FigureSpec(
        glyphs=tuple(
            Line(layer, "t", column, colour, 2.0, label=label)
            for layer, colour, label in zip(RUN_LAYERS, RUN_COLOURS, names, strict=False)
        ),
        x=Axis("time t (s)"),
        y=Axis(ylabel),
        legend="bottom",
        legend_cols=2,
        inches=RUNS_INCHES,
    )


for _kind in _AXES:
    register(_kind, runs_spec(_kind), RUN_LAYERS)

PROTOCOL_TRAJECTORIES = register(
    "protocol_trajectories",
    FigureSpec(
        glyphs=(
            *(
                Line(f"bin{k}", "t", "stretch", colour, 1.2, alpha=0.9)
                for k, colour in enumerate(VIRIDIS_BINS)
            ),
            Line("lambda_m", "t", "stretch", "#111111", 2.0, "dashed"),
        ),
        x=Axis("time t (s)"),
        y=Axis("stretch λ_i"),
        legend=None,
    ),
    TRAJECTORY_LAYERS,
)


def titin_map_spec(xlabel: str = "λ_M: whole-muscle stretch") -> FigureSpec:
    """The titin map over lambda_M (or, with its label, chi_BM) x k_T."""
    return FigureSpec(
        glyphs=(
            Image("growth"),
            Line("critical", "lambda_m", "kt", "#111111", 2.0, label="critical k_T (T2)"),
            Scatter(
                "marked",
                "lambda_m",
                "kt",
                "#ffd700",
                14,
                line_color="black",
                label="the stabiliser alone",
            ),
        ),
        x=Axis(xlabel),
        y=Axis("titin stiffness k_T (F0 per unit stretch)"),
        # one column: two, centred under the dashboard's 168-px frame at 1366 x 768,
        # reached 45 px past the plot's left edge
        legend="bottom",
        legend_cols=1,
        colorbar=ColorBar(RDBU_R, "asinh(growth rate / 0.05 1/s)"),
        height=420,
        inches=MAP_INCHES,
    )


TITIN_MAP = register("titin_map", titin_map_spec(), TITIN_MAP_LAYERS)


def curve_spec(xlabel: str, ylabel: str, colour: str = "#1f5fbf") -> FigureSpec:
    """One measured curve (layer ``curve``, columns x, y) with a marker at each point."""
    return FigureSpec(
        glyphs=(
            Line("curve", "x", "y", colour, 2.0),
            Scatter("curve", "x", "y", colour, 7),
        ),
        x=Axis(xlabel),
        y=Axis(ylabel),
        legend=None,
    )


register("curve", curve_spec("x", "y"), ("curve",))
