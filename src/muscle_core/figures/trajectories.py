"""Stretch trajectories: Figs. 3, 6 and 7 (one panel per run) and the live view."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ..results import SimulationResult
from .spec import (
    Axis,
    Band,
    FigureSpec,
    Line,
    PlotData,
    PlotGrid,
    empty,
    nan_joined,
    register,
    setting,
    vertical,
)
from .style import COLORS, FIGURE_HEIGHT, VIRIDIS_BINS

__all__ = [
    "TRAJECTORIES",
    "TRAJECTORY_ALL_LINES",
    "TRAJECTORY_LAYERS",
    "TRAJECTORY_MAX_LINES",
    "representative_segments",
    "stretch_panels",
    "trajectory_data",
    "with_time",
]

Array = NDArray[np.float64]

#: up to this many segments every line is drawn (the paper's N = 17 included)
TRAJECTORY_ALL_LINES = 32
#: above that, this many representative lines and the envelope of all segments (what a
#: screen can tell apart; a move at N = 1000 then sends tens of kilobytes, not megabytes)
TRAJECTORY_MAX_LINES = 12
#: the data layers of :func:`trajectory_data`: one NaN-separated curve per colour bin,
#: the envelope of every segment, the player's time marker
TRAJECTORY_LAYERS = (*(f"bin{k}" for k in range(len(VIRIDIS_BINS))), "envelope", "marker")

TRAJECTORIES = register(
    "trajectories",
    FigureSpec(
        glyphs=(
            Band("envelope", "t", "lo", "hi", COLORS["envelope"], 0.18),
            *(
                Line(f"bin{k}", "t", "stretch", colour, 1.4, alpha=0.9)
                for k, colour in enumerate(VIRIDIS_BINS)
            ),
            Line("marker", "t", "stretch", COLORS["marker"], 1.5, "dashed"),
        ),
        x=Axis("time t (s)"),
        y=Axis("stretch λ_i"),
        legend=None,
        height=FIGURE_HEIGHT,
    ),
    TRAJECTORY_LAYERS,
)


def representative_segments(n: int, most: int = TRAJECTORY_MAX_LINES) -> NDArray[np.intp]:
    """Ranks (in order of initial stretch) of the lines drawn: all of them up to
    :data:`TRAJECTORY_ALL_LINES`, else ``most`` ranks evenly spread from the lowest start
    to the highest."""
    if n <= max(most, TRAJECTORY_ALL_LINES):
        return np.arange(n)
    return np.unique(np.rint(np.linspace(0, n - 1, most)).astype(np.intp))


def trajectory_data(result: SimulationResult, time: float | None = None) -> PlotData:
    """Columns of the Fig. 3 style plot: the stretch l_i(t) of the segments.

    The segments are sorted by initial stretch into 8 colour bins (viridis, dark =
    lowest start); bin k is layer ``bin{k}``, one NaN-separated curve (columns ``t``,
    ``stretch``), so the plot has the same layers for N = 3 or N = 1000 (with fewer
    than 8 segments some bins are empty). Up to :data:`TRAJECTORY_ALL_LINES` segments
    every line is drawn; above, :data:`TRAJECTORY_MAX_LINES` lines evenly spread over the
    initial ranks (:func:`representative_segments`, lowest and highest included) and layer
    ``envelope``, the band between the lowest and highest stretch of all segments at
    each time (``t``, ``lo``, ``hi``). ``time`` (s), if given, is marked (:func:`with_time`).
    """
    chain = result.chain
    lam = result.stretch
    t = result.t
    n = lam.shape[1]
    order = np.argsort(lam[0], kind="stable")
    n_bins = min(len(VIRIDIS_BINS), n)
    bin_of_rank = np.concatenate(
        [np.full(len(g), k) for k, g in enumerate(np.array_split(np.arange(n), n_bins))]
    )
    drawn = representative_segments(n)
    layers = {name: empty("t", "stretch") for name in TRAJECTORY_LAYERS}
    for k in range(n_bins):
        ranks = drawn[bin_of_rank[drawn] == k]
        if ranks.size:
            slot = round(k * (len(VIRIDIS_BINS) - 1) / max(n_bins - 1, 1))
            tt, yy = nan_joined(t, lam[:, order[ranks]])
            layers[f"bin{slot}"] = {"t": tt, "stretch": yy}
    if drawn.size < n:
        layers["envelope"] = {"t": t, "lo": lam.min(axis=1), "hi": lam.max(axis=1)}
    else:
        layers["envelope"] = empty("t", "lo", "hi")
    finite = lam[np.isfinite(lam)]
    ylo, yhi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 2.0)
    pad = max(0.05 * (yhi - ylo), 1e-4)
    shown = "" if drawn.size == n else f"; {drawn.size} of {n} lines, band: all"
    title = (
        f"λ_M = {setting(chain.lambda_m)}, χ_BM = {setting(chain.muscle.chi_bm)}, "
        f"N = {chain.segments} (colour: initial stretch{shown})"
    )
    t_end = float(t[-1]) if t.size else 1.0
    data = PlotData(
        "trajectories",
        layers,
        title,
        (0.0, t_end if t_end > 0 else 1.0),
        (ylo - pad, yhi + pad),
    )
    return with_time(data, time)


def with_time(data: PlotData, time: float | None) -> PlotData:
    """``data`` (of :func:`trajectory_data`) with the current time marked (None: none)."""
    return data.with_layers(marker=vertical(time, *data.ylim, "t", "stretch"))


def stretch_panels(results: Mapping[str, SimulationResult]) -> PlotGrid:
    """Figs. 3, 6 and 7: one :func:`trajectory_data` panel per labelled run.

    The key of each run is its panel's title; each panel keeps its own stretch axis.
    """
    if not results:
        raise ValueError("results must name at least one run; got none")
    panels = tuple(_retitled(trajectory_data(res), str(label)) for label, res in results.items())
    return PlotGrid(panels, cols=min(3, len(panels)))


def _retitled(data: PlotData, title: str) -> PlotData:
    return data.with_layers(title=title)
