"""The eigenvalue figure (Appendix A): the paper's undamped spectrum against the damped one."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..chain import Chain
from ..stability import (
    LinearCoefficients,
    StabilityReport,
    damped_spectrum,
    linear_coefficients,
    report,
    undamped_spectrum,
)
from .spec import (
    Axis,
    FigureSpec,
    PlotData,
    Region,
    Rule,
    Scatter,
    Text,
    notes,
    register,
    setting,
)
from .style import COLORS, LEGEND_SIZE, NOTE_SIZE, SPECTRUM_FRAME

__all__ = [
    "SPECTRUM",
    "SPECTRUM_LAYERS",
    "SPECTRUM_MAX_POINTS",
    "SPECTRUM_SCALE",
    "asinh_scale",
    "asinh_ticks",
    "inverse_asinh_scale",
    "spectrum_data",
]

Array = NDArray[np.float64]

#: eigenvalue scale of the spectrum axes, 1/s: linear inside about +-SPECTRUM_SCALE
SPECTRUM_SCALE = 0.1
#: a spectrum with more points than this is thinned to one point per screen cell
SPECTRUM_MAX_POINTS = 400
#: screen cells across each axis (about one pixel of the plotting area)
SCREEN_CELLS = 420


def asinh_scale(z: ArrayLike, scale: float = SPECTRUM_SCALE) -> Array:
    """Signed log transform asinh(z / 2s) / ln 10 (s = ``scale``, in the units of z).

    Linear for |z| << s, and equal to sign(z) log10(|z| / s) up to O((s/z)^2) for
    |z| >> s, so eigenvalues from ~0.1 to ~1e10 1/s and of both signs share one axis.
    """
    return np.arcsinh(np.asarray(z, dtype=float) / (2.0 * scale)) / math.log(10.0)


def inverse_asinh_scale(y: ArrayLike, scale: float = SPECTRUM_SCALE) -> Array:
    """Inverse of :func:`asinh_scale`."""
    return 2.0 * scale * np.sinh(np.asarray(y, dtype=float) * math.log(10.0))


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power(k: int) -> str:
    return {0: "1", 1: "10"}.get(k, "10" + str(k).translate(_SUPERSCRIPT))


def asinh_ticks(
    limit: float, scale: float = SPECTRUM_SCALE, gap: float = 0.0
) -> list[tuple[float, str]]:
    """Ticks (position, label in real units) of an :func:`asinh_scale` axis to +-limit.

    Labels are powers of ten from 1 upwards, every decade or every other one; with
    ``gap`` (axis units: about one a decade), every so many decades that no two ticks
    lie closer than ``gap`` (and none closer to 0).
    """
    top = max(0, math.ceil(math.log10(max(limit, 1.0))))
    step = max(1 if top <= 5 else 2, math.ceil(gap - 1e-9))
    ticks = [(0.0, "0")]
    for k in range(0, top + 1, step):
        pos = float(asinh_scale(10.0**k, scale))
        if pos >= gap:
            ticks += [(pos, _power(k)), (-pos, "\u2212" + _power(k))]
    return sorted(ticks)


#: the least gap between the vertical axis's ticks, a fraction of its range: the plot is
#: shorter than it is wide (its frame some 115 px tall in a 1366x768 laptop's column), and
#: closer labels overlap (+-1 sat on 0)
YTICK_GAP = 0.15


#: the data layers of :func:`spectrum_data`, bottom to top
SPECTRUM_LAYERS = ("undamped", "damped", "unstable_note")

_HOVER = (
    ("Re ω (1/s)", "re", "{0.000e}"),
    ("Im ω (1/s)", "im", "{0.000e}"),
    ("mode k", "mode", ""),
)
# signed-log axes (asinh_scale); the labels short enough for a laptop's narrow column
_X = Axis("Re ω (1/s), signed-log axis", rotation=40)
_Y = Axis("Im ω (1/s), signed-log axis")

SPECTRUM = register(
    "spectrum",
    FigureSpec(
        glyphs=(
            # the unstable half-plane Re > 0, however far one zooms
            Region(COLORS["unstable"], 0.08, left=0.0),
            Rule(0.0, "width", COLORS["axes"]),
            Rule(0.0, "height", COLORS["axes"]),
            Scatter(
                "undamped", "x", "y", COLORS["undamped"], 9, "square", 0.85,
                label="undamped (paper, √ restored)", hover=_HOVER,
            ),
            Scatter(
                "damped", "x", "y", COLORS["damped"], 7, "circle", 0.85,
                label="damped (with ∂F/∂ε̇)", hover=_HOVER,
            ),
            Text("unstable_note", "x", "y", "text", COLORS["unstable"], size=NOTE_SIZE),
        ),
        x=_X,
        y=_Y,
        legend="bottom_left",
        legend_size=LEGEND_SIZE - 1,
        height=None,
        frame=SPECTRUM_FRAME,
        inches=(6.0, 6.0),
        aspect=1.0,
    ),
    SPECTRUM_LAYERS,
)  # fmt: skip


def _on_screen(x: Array, y: Array, span: float, keep: int) -> NDArray[np.intp]:
    """Indices of the points to draw: all of them up to :data:`SPECTRUM_MAX_POINTS`, else
    the first point in each screen cell (and always point ``keep``), in order."""
    if x.size <= SPECTRUM_MAX_POINTS:
        return np.arange(x.size)
    cell = span / SCREEN_CELLS
    cells = np.stack([np.floor(x / cell), np.floor(y / cell)], axis=1)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.union1d(first, [keep])


def spectrum_data(
    chain: Chain,
    rep: StabilityReport | None = None,
    *,
    coefficients: LinearCoefficients | None = None,
) -> PlotData:
    """Columns of the eigenvalue plot: both spectra of the linearised chain, 1/s.

    Two closed-form spectra of 2(N-1) eigenvalues each, from :mod:`muscle_core.stability`:
    the paper's undamped one (force-velocity term dropped, with the square root its
    print lacks) and the damped one (per-mode quadratic of docs/errata.md, the growth rate a
    simulation shows). Columns ``x``, ``y`` are :func:`asinh_scale` of the real and
    imaginary parts (the axes); ``re``, ``im`` the values, ``mode`` the mode number k.
    ``rep``: the chain's :func:`~muscle_core.stability.report`, and ``coefficients`` its
    :func:`~muscle_core.stability.linear_coefficients`, if the caller has them. A
    spectrum of more than :data:`SPECTRUM_MAX_POINTS` points keeps one point per
    screen cell (about a pixel), its largest real part always among them. The unstable
    half-plane Re > 0 is shaded (a static region of the spec); the title has the largest
    real parts.
    """
    lc = linear_coefficients(chain) if coefficients is None else coefficients
    und = undamped_spectrum(chain, coefficients=lc)
    dam = damped_spectrum(chain, coefficients=lc)
    rep = report(chain, coefficients=lc) if rep is None else rep
    n_modes = chain.segments - 1
    mode = np.concatenate([np.arange(1, n_modes + 1)] * 2).astype(float)
    limit = float(
        max(
            np.abs(und.real).max(),
            np.abs(und.imag).max(),
            np.abs(dam.real).max(),
            np.abs(dam.imag).max(),
            10.0,
        )
    )
    edge = float(asinh_scale(limit)) + 0.8
    ticks = tuple(asinh_ticks(limit))
    yticks = tuple(asinh_ticks(limit, gap=YTICK_GAP * 2.0 * edge))

    def points(z: NDArray[np.complex128]) -> dict[str, Array]:
        x, y = asinh_scale(z.real), asinh_scale(z.imag)
        k = _on_screen(x, y, 2.0 * edge, int(np.argmax(z.real)))
        return {
            "x": x[k],
            "y": y[k],
            "re": z.real[k],
            "im": z.imag[k],
            "mode": mode[: z.size][k],
        }

    layers = {
        "undamped": points(und),
        "damped": points(dam),
        "unstable_note": notes([edge * 0.5], [edge * 0.97], ["unstable\nRe ω > 0"]),
    }
    title = (
        f"λ_M = {setting(chain.lambda_m)}, N = {chain.segments}, "
        f"χ_BM = {setting(chain.muscle.chi_bm)}: " + rep.word
    ) + (
        f"\nmax Re ω: damped {_rate(rep.growth_rate_predicted)}, "
        f"undamped {_rate(rep.growth_rate_undamped)}"
    )
    return PlotData(
        "spectrum", layers, title, (-edge, edge), (-edge, edge), xticks=ticks, yticks=yticks
    )


def _rate(x: float) -> str:
    """A rate in 1/s, without the sign of a zero."""
    return f"{x + 0.0:.3g} 1/s" if x != 0.0 else "0 1/s"
