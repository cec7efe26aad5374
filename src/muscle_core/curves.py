"""Hill-type characteristic curves: active and passive force-length, force-velocity.

The paper never writes F_A, F_P or F_V (eq. Hill_force_stability). Each curve here is a
published one, written as data plus an exact derivative, one class per curve, in the
manner of ``sympy.physics.biomechanics.curve``.

Conventions: stretch ``l`` is fibre length over optimal length (dimensionless); ``e`` is
strain rate over the maximum strain rate eps0 (dimensionless, negative = shortening).
Force-length curves are normalised by F0; the force-velocity curve is a multiplier.

A *family* bundles the three curves of one source. Adding a family means adding one
:class:`CurveFamily` to :data:`FAMILIES`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

__all__ = [
    "FAMILIES",
    "Curve",
    "CurveFamily",
    "DeGroote2016ActiveForceLength",
    "DeGroote2016ForceVelocity",
    "DeGroote2016PassiveForceLength",
    "ExponentialPassiveForceLength",
    "PiecewisePolynomial",
    "StackedPiecewise",
    "SFUActiveForceLength",
    "SFUForceVelocity",
    "SFUPassiveForceLength",
    "Thelen2003ActiveForceLength",
    "Thelen2003ForceVelocity",
    "Thelen2003PassiveForceLength",
    "get_family",
]


class Curve(ABC):
    """A scalar curve y = f(x) with an exact derivative, vectorised over numpy arrays."""

    #: where the constants come from
    source: str = ""
    #: the curve as a PiecewisePolynomial, when it is one (lets the chain fuse curves)
    piecewise: PiecewisePolynomial | None = None
    #: a passive curve's slack stretch: f = 0 for x <= slack, increasing beyond it
    #: (None: increasing everywhere)
    slack: float | None = None

    def __call__(self, x: ArrayLike) -> Array:
        return self.value(x)

    def value(self, x: ArrayLike) -> Array:
        """f(x); subclasses override it where the value alone is cheaper."""
        return self.value_and_derivative(x)[0]

    def derivative(self, x: ArrayLike) -> Array:
        """Exact first derivative df/dx."""
        return self.value_and_derivative(x)[1]

    @abstractmethod
    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        """Return (f(x), f'(x)) sharing the work between both."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class ForceVelocityCurve(Curve):
    """A force-velocity multiplier F_V(e), increasing on ``[e_min, e_top]``.

    Outside ``[e_min, e_max]`` the curve is flat (or unbounded, for De Groote). The
    inverse is taken on the increasing part, up to ``e_top``, the curve's first maximum
    (e_max where there is none): the sfu curve's last cubic peaks at e_top = 0.7197
    (1.5950562) and then dips by 1e-5 to 1.5950466 at e_max = 0.75, where the published
    curve's inverse would have two roots and would jump from e = 0.705 to 0.75 at one
    force (docs/errata.md).
    """

    e_min: float = -1.0
    e_max: float = 1.0

    #: interior points where the curve's formula changes; the inverse brackets by them
    knots: tuple[float, ...] = ()

    def slopes_at_zero(self) -> tuple[float, float]:
        """(F_V'(0-), F_V'(0+)): the shortening and lengthening slopes at e = 0.

        Equal for a curve that is smooth at zero velocity; a kinked one (Thelen's)
        overrides this. The chain linearised about rest then has one damping per side.
        """
        d = float(self.derivative(0.0))
        return d, d

    @cached_property
    def e_top(self) -> float:
        """The curve's first local maximum on ``[e_min, e_max]``, else e_max: where the
        derivative first turns negative on a grid of 40,001 points, then bisected to
        round-off."""
        grid = np.linspace(self.e_min, self.e_max, 40_001)
        falls = np.flatnonzero(self.derivative(grid) < 0.0)
        if falls.size == 0:
            return float(self.e_max)
        if falls[0] == 0:
            return float(self.e_min)
        lo, hi = float(grid[falls[0] - 1]), float(grid[falls[0]])
        while hi - lo > 4.0 * np.finfo(float).eps * max(1.0, abs(hi)):
            mid = 0.5 * (lo + hi)
            if float(self.derivative(mid)) < 0.0:
                hi = mid
            else:
                lo = mid
        return lo

    def inverse(self, y: ArrayLike) -> Array:
        """The strain rate e with F_V(e) = y, clamped to [e_min, e_top] (the curve's
        increasing part: :attr:`e_top`).

        Generic and safeguarded: the bracket is the knot interval whose end values
        enclose y, the start is the secant between them, then Newton steps, replaced by
        a bisection whenever they would leave the bracket (rtsafe). Families with a
        closed-form inverse override this.
        """
        y = np.asarray(y, dtype=float)
        top = self.e_top
        knots = np.array([self.e_min, *(k for k in self.knots if k < top), top])
        vals = self(knots)
        y_c = np.clip(y, vals[0], vals[-1])
        k = np.clip(np.searchsorted(vals, y_c), 1, knots.size - 1)
        lo, hi = knots[k - 1], knots[k]
        v_lo, v_hi = vals[k - 1], vals[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(v_hi > v_lo, lo + (y_c - v_lo) / (v_hi - v_lo) * (hi - lo), lo)
        eps = np.finfo(float).eps
        tol = 4.0 * eps * np.maximum(1.0, np.abs(y_c))
        for _ in range(100):
            f, df = self.value_and_derivative(x)
            r = f - y_c
            done = (np.abs(r) <= tol) | (hi - lo <= 4.0 * eps * np.maximum(1.0, np.abs(x)))
            if done.all():
                break
            lo = np.where(r < 0, x, lo)
            hi = np.where(r > 0, x, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = x - r / df
            newton = np.isfinite(step) & (step > lo) & (step < hi)
            x = np.where(done, x, np.where(newton, step, 0.5 * (lo + hi)))
        return np.where(np.isnan(y), np.nan, x)


class PiecewisePolynomial:
    """Piecewise polynomial, each piece written in powers of (x - its left breakpoint).

    ``breaks`` are the interior breakpoints (sorted); ``pieces`` holds one coefficient
    list per interval, highest power first, so ``len(pieces) == len(breaks) + 1``.
    Piece k covers ``breaks[k-1] <= x < breaks[k]``; the outer pieces are unbounded.
    """

    def __init__(
        self, breaks: Sequence[float], pieces: Sequence[Sequence[float]], shifts: Sequence[float]
    ) -> None:
        if len(pieces) != len(breaks) + 1 or len(shifts) != len(pieces):
            raise ValueError("need one coefficient list and one shift per interval")
        degree = max(len(p) for p in pieces) - 1
        coeffs = np.zeros((len(pieces), degree + 1))
        for k, p in enumerate(pieces):
            coeffs[k, degree + 1 - len(p) :] = p
        self.breaks = np.asarray(breaks, dtype=float)
        self.shifts = np.asarray(shifts, dtype=float)
        self.coeffs = coeffs
        powers = np.arange(degree, 0, -1, dtype=float)
        dcoeffs = coeffs[:, :-1] * powers if degree > 0 else np.zeros((len(pieces), 1))
        #: the derivative's coefficients, one row per piece as ``coeffs`` (same shifts)
        self.dcoeffs = dcoeffs

    @staticmethod
    def _horner(c: Array, dx: Array) -> Array:
        y = c[:, 0] * dx if c.shape[1] > 1 else c[:, 0].copy()
        for j in range(1, c.shape[1] - 1):
            y += c[:, j]
            y *= dx
        if c.shape[1] > 1:
            y += c[:, -1]
        return y

    def value(self, x: ArrayLike) -> Array:
        x = np.asarray(x, dtype=float)
        k = self.breaks.searchsorted(x, side="right")
        return self._horner(self.coeffs[k.ravel()], (x - self.shifts[k]).ravel()).reshape(x.shape)

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        x = np.asarray(x, dtype=float)
        k = self.breaks.searchsorted(x, side="right").ravel()
        dx = x.ravel() - self.shifts[k]
        y = self._horner(self.coeffs[k], dx).reshape(x.shape)
        dy = self._horner(self.dcoeffs[k], dx).reshape(x.shape)
        return y, dy


class StackedPiecewise:
    """Two piecewise polynomials evaluated in one pass: one search, one gather, one Horner.

    For a right-hand side called thousands of times on a few dozen segments, numpy's
    per-call overhead dominates; stacking F_V(e) and F_P(l) halves it. ``lower`` must be
    constant outside its breakpoints and ``upper`` constant below its first one, so that
    clipping the inputs is exact; the lower input is then shifted below the upper's range.
    """

    def __init__(self, lower: PiecewisePolynomial, upper: PiecewisePolynomial) -> None:
        def const(k: int, pp: PiecewisePolynomial) -> bool:
            return bool(np.all(pp.coeffs[k, :-1] == 0.0))

        if not (const(0, lower) and const(-1, lower) and const(0, upper)):
            raise ValueError("stacking needs constant outer pieces")
        self.lower_clip = (lower.breaks[0] - 1.0, lower.breaks[-1] + 1.0)
        self.upper_min = upper.breaks[0] - 1.0
        sep = self.upper_min - 1.0
        self.offset = sep - 1.0 - self.lower_clip[1]
        degree = max(lower.coeffs.shape[1], upper.coeffs.shape[1])

        def padded(c: Array) -> Array:
            out = np.zeros((c.shape[0], degree))
            out[:, degree - c.shape[1] :] = c
            return out

        self.breaks = np.concatenate([lower.breaks + self.offset, [sep], upper.breaks])
        self.shifts = np.concatenate([lower.shifts + self.offset, upper.shifts])
        self.coeffs = np.vstack([padded(lower.coeffs), padded(upper.coeffs)])
        self._buf = np.empty(0)

    def values(self, x_lower: Array, x_upper: Array) -> tuple[Array, Array]:
        """(lower(x_lower), upper(x_upper)) for 1-D inputs."""
        n = x_lower.size
        if self._buf.size != n + x_upper.size:
            self._buf = np.empty(n + x_upper.size)
        z = self._buf
        np.clip(x_lower, *self.lower_clip, out=z[:n])
        z[:n] += self.offset
        np.maximum(x_upper, self.upper_min, out=z[n:])
        k = self.breaks.searchsorted(z, side="right")
        c = self.coeffs[k]
        dx = z - self.shifts[k]
        y = c[:, 0] * dx
        for j in range(1, c.shape[1] - 1):
            y += c[:, j]
            y *= dx
        y += c[:, -1]
        return y[:n], y[n:]


# --------------------------------------------------------------------------------------
# SFU (sfu-nml/flexodeal, flexodeal.cc): the SFU muscle group's own curves, the default.
# --------------------------------------------------------------------------------------
_FLEXODEAL = "sfu-nml/flexodeal, flexodeal.cc (muscle constitutive functions)"


class SFUActiveForceLength(Curve):
    """F_A(l) = sum_k a_k sin(b_k l + c_k) on 0.4 <= l <= 1.75, zero outside.

    Peak 0.9984 at l = 0.9772, F_A(1) = 0.9941. Kept exactly as published, edge
    artefacts included (F_A(0.4) = -0.0043, a jump of -0.0029 at l = 1.75).
    """

    source = _FLEXODEAL
    l_min, l_max = 0.4, 1.75
    a = np.array([0.642587074375392, 0.325979591577056, 0.328204247867325,
                  0.015388902741327, 0.139240359517525, 0.001801867529599,
                  0.012560837549867])  # fmt: skip
    b = np.array([1.290128342448810, 5.308969899884336, 6.744187042136006,
                  19.823676877725276, 8.038287396059996, 32.237736486095052,
                  23.117614057963024])  # fmt: skip
    c = np.array([0.629168420414746, -4.520101562237307, 1.689155892259429,
                  -7.386155292116579, 2.543022326676525, -6.454098315528945,
                  -2.643346778503341])  # fmt: skip

    def _phase(self, x: ArrayLike) -> tuple[Array, Array, bool]:
        x = np.asarray(x, dtype=float)
        inside = bool(x.size) and (
            np.minimum.reduce(x, axis=None) >= self.l_min
            and np.maximum.reduce(x, axis=None) <= self.l_max
        )
        phase = np.multiply.outer(x, self.b)
        phase += self.c
        return x, phase, inside

    def value(self, x: ArrayLike) -> Array:
        x, phase, inside = self._phase(x)
        y = np.sin(phase, out=phase).dot(self.a)
        return y if inside else np.where((x >= self.l_min) & (x <= self.l_max), y, 0.0)

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        x, phase, inside = self._phase(x)
        y = np.sin(phase).dot(self.a)
        dy = np.cos(phase).dot(self.a * self.b)
        if inside:
            return y, dy
        on = (x >= self.l_min) & (x <= self.l_max)
        return np.where(on, y, 0.0), np.where(on, dy, 0.0)


class SFUPassiveForceLength(Curve):
    """Piecewise quadratic passive curve, zero for l <= 1, linear beyond l = 1.65."""

    source = _FLEXODEAL
    slack = 1.0
    piecewise = PiecewisePolynomial(
        breaks=[1.0, 1.25, 1.5, 1.65],
        pieces=[
            [0.0],
            [2.353844827629192, 0.0, 0.0],
            [3.436356700507747, 1.176922413814596, 0.1471153017268245],
            [0.4274082856676522, 2.8951007640684696, 0.6561181989622077],
            [3.023323249768765, 1.1],
        ],
        shifts=[0.0, 1.0, 1.25, 1.5, 1.65],
    )

    def value(self, x: ArrayLike) -> Array:
        return self.piecewise.value(x)

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        return self.piecewise.value_and_derivative(x)


class SFUForceVelocity(ForceVelocityCurve):
    """Piecewise cubic force-velocity multiplier; F_V(0) = 1, F_V'(0) = 6.091.

    Flat at 0 for e < -1.2 and at 1.595 for e >= 0.75; C1 everywhere, with a jump in
    curvature at e = 0 (42.9 on the left, 372 on the right).
    """

    source = _FLEXODEAL
    e_min, e_max = -1.2, 0.75
    knots = (-0.25, 0.0, 0.05)
    piecewise = PiecewisePolynomial(
        breaks=[-1.2, -0.25, 0.0, 0.05, 0.75],
        pieces=[
            [0.0],
            [0.25792669408341773, 0.14317485143460784, 0.0, 0.0],
            [29.825565394304522, -0.9435495605479662, 0.9703687419567255, 0.3503552027590582],
            [-3165.6847983144276, 186.19612494819665, 6.090887473114851, 1.0],
            [0.6882206253246714, -1.413963071288272, 0.9678639805763023, 1.3743240862369306],
            [1.5950466421954534],
        ],
        shifts=[0.0, -1.2, -0.25, 0.0, 0.05, 0.75],
    )

    def value(self, x: ArrayLike) -> Array:
        return self.piecewise.value(x)

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        return self.piecewise.value_and_derivative(x)


# --------------------------------------------------------------------------------------
# De Groote et al. 2016, Ann Biomed Eng 44:2922 (sympy.physics.biomechanics defaults).
# --------------------------------------------------------------------------------------
_DEGROOTE = "De Groote et al. 2016, Ann Biomed Eng 44:2922, eqs. (A1)-(A4)"


class DeGroote2016ActiveForceLength(Curve):
    """F_A(l) = sum_i b1_i exp(-0.5 ((l - b2_i) / (b3_i + b4_i l))^2)."""

    source = _DEGROOTE
    b1 = np.array([0.814, 0.433, 0.1])
    b2 = np.array([1.06, 0.717, 1.0])
    b3 = np.array([0.162, -0.0299, 0.354])
    b4 = np.array([0.0633, 0.2, 0.0])

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        x = np.asarray(x, dtype=float)
        xx = x[..., None]
        w = self.b3 + self.b4 * xx
        z = (xx - self.b2) / w
        g = self.b1 * np.exp(-0.5 * z * z)
        # dz/dl = (w - (l - b2) b4) / w^2
        dz = (w - (xx - self.b2) * self.b4) / (w * w)
        return g.sum(axis=-1), (-g * z * dz).sum(axis=-1)


class ExponentialPassiveForceLength(Curve):
    """F_P(l) = (exp(kPE (l - 1) / e0) - 1) / (exp(kPE) - 1), the form De Groote et al.
    2016 and Thelen 2003 share; F_P(1) = 0 and F_P(1 + e0) = 1.

    ``slack``: 1 for zero at l <= 1 (Thelen), or None for the formula everywhere,
    slightly negative below l = 1 (De Groote).
    """

    k_pe: float
    e0: float

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        x = np.asarray(x, dtype=float)
        s = self.k_pe / self.e0
        den = np.expm1(self.k_pe)
        if self.slack is None:
            ex = np.exp(s * (x - 1.0))
            return (ex - 1.0) / den, s * ex / den
        ex = np.exp(s * (np.maximum(x, 1.0) - 1.0))
        on = x > 1.0
        return np.where(on, (ex - 1.0) / den, 0.0), np.where(on, s * ex / den, 0.0)


class DeGroote2016PassiveForceLength(ExponentialPassiveForceLength):
    """F_P(l) = (exp(kPE (l - 1) / e0) - 1) / (exp(kPE) - 1); not clamped below l = 1."""

    source = _DEGROOTE
    k_pe, e0 = 4.0, 0.6


class DeGroote2016ForceVelocity(ForceVelocityCurve):
    """F_V(e) = d1 log(d2 e + d3 + sqrt((d2 e + d3)^2 + 1)) + d4; F_V(0) = 1.0023.

    An inverse hyperbolic sine, so the inverse is closed form. Unbounded both ways.
    """

    source = _DEGROOTE
    d1, d2, d3, d4 = -0.318, -8.149, -0.374, 0.886
    e_min, e_max = -1.0, 1.0

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        x = np.asarray(x, dtype=float)
        z = self.d2 * x + self.d3
        return self.d1 * np.arcsinh(z) + self.d4, self.d1 * self.d2 / np.sqrt(z * z + 1.0)

    @cached_property
    def _range(self) -> tuple[float, float]:
        """F_V at e_min and e_max, ascending (floats: the overdamped balance calls
        :meth:`inverse` in its Newton loop, where numpy on two points costs 3x the rest)."""
        ends = [
            self.d1 * math.asinh(self.d2 * e + self.d3) + self.d4 for e in (self.e_min, self.e_max)
        ]
        return min(ends), max(ends)

    def inverse(self, y: ArrayLike) -> Array:
        y = np.asarray(y, dtype=float)
        # a force beyond the curve's values at e_min and e_max gives that end; clipped
        # first, as sinh of it overflows (a force far outside, e.g. the overdamped
        # chain's F / a as the activation a goes to 0)
        lo, hi = self._range
        e = (np.sinh((np.clip(y, lo, hi) - self.d4) / self.d1) - self.d3) / self.d2
        return np.clip(e, self.e_min, self.e_max)


# --------------------------------------------------------------------------------------
# Thelen 2003, J Biomech Eng 125:70 (OpenSim Thelen2003Muscle defaults).
# --------------------------------------------------------------------------------------
_THELEN = "Thelen 2003, J Biomech Eng 125:70, eqs. (3), (4), (6)"


class Thelen2003ActiveForceLength(Curve):
    """F_A(l) = exp(-(l - 1)^2 / gamma), gamma = 0.45."""

    source = _THELEN
    gamma = 0.45

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        x = np.asarray(x, dtype=float)
        y = np.exp(-((x - 1.0) ** 2) / self.gamma)
        return y, -2.0 * (x - 1.0) / self.gamma * y


class Thelen2003PassiveForceLength(ExponentialPassiveForceLength):
    """F_P(l) = (exp(kPE (l - 1) / e0) - 1) / (exp(kPE) - 1) for l > 1, else 0."""

    source = _THELEN
    k_pe, e0 = 5.0, 0.6
    slack = 1.0


class Thelen2003ForceVelocity(ForceVelocityCurve):
    """Hill hyperbola (e <= 0) and Thelen's eccentric branch (e > 0), full activation.

    Concentric: (1 + e) / (1 - e / Af), zero for e <= -1. Eccentric:
    (1 + e k Flen) / (1 + e k), k = (2 + 2/Af) / (Flen - 1). Slope 5 at 0-, 10 at 0+:
    a kink at zero velocity, which is hard on any implicit integrator.
    """

    source = _THELEN
    af, flen = 0.25, 1.4
    e_min, e_max = -1.0, 50.0

    @property
    def k(self) -> float:
        return (2.0 + 2.0 / self.af) / (self.flen - 1.0)

    def value_and_derivative(self, x: ArrayLike) -> tuple[Array, Array]:
        x = np.asarray(x, dtype=float)
        af, flen, k = self.af, self.flen, self.k
        xc = np.clip(x, -1.0, 0.0)
        dc = 1.0 - xc / af
        conc = (1.0 + xc) / dc
        dconc = (1.0 + 1.0 / af) / (dc * dc)
        xe = np.maximum(x, 0.0)
        de = 1.0 + xe * k
        ecc = (1.0 + xe * k * flen) / de
        decc = k * (flen - 1.0) / (de * de)
        y = np.where(x > 0.0, ecc, np.where(x > -1.0, conc, 0.0))
        dy = np.where(x > 0.0, decc, np.where(x > -1.0, dconc, 0.0))
        return y, dy

    def slopes_at_zero(self) -> tuple[float, float]:
        """(1 + 1/Af, k (Flen - 1)) = (5, 10): the two branches' slopes at e = 0."""
        return 1.0 + 1.0 / self.af, self.k * (self.flen - 1.0)

    def inverse(self, y: ArrayLike) -> Array:
        y = np.asarray(y, dtype=float)
        af, flen, k = self.af, self.flen, self.k
        yc = np.clip(y, 0.0, flen * (1.0 - 1e-12))
        conc = (yc - 1.0) / (1.0 + yc / af)
        ecc = (yc - 1.0) / (k * (flen - yc))
        return np.clip(np.where(yc > 1.0, ecc, conc), self.e_min, self.e_max)


@dataclass(frozen=True)
class CurveFamily:
    """The three curves of one published source."""

    name: str
    active: Curve
    passive: Curve
    velocity: ForceVelocityCurve
    citation: str
    #: stretches on which the curves are defined and meaningful (for plots and dips)
    domain: tuple[float, float] = (0.4, 1.8)


FAMILIES: dict[str, CurveFamily] = {
    f.name: f
    for f in (
        CurveFamily(
            "sfu",
            SFUActiveForceLength(),
            SFUPassiveForceLength(),
            SFUForceVelocity(),
            _FLEXODEAL,
            (0.4, 1.75),
        ),
        CurveFamily(
            "degroote2016",
            DeGroote2016ActiveForceLength(),
            DeGroote2016PassiveForceLength(),
            DeGroote2016ForceVelocity(),
            _DEGROOTE,
        ),
        CurveFamily(
            "thelen2003",
            Thelen2003ActiveForceLength(),
            Thelen2003PassiveForceLength(),
            Thelen2003ForceVelocity(),
            _THELEN,
        ),
    )
}


def get_family(name: str) -> CurveFamily:
    """The curve family called ``name``; a ValueError naming the choices otherwise."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise ValueError(f"curves must be one of {', '.join(FAMILIES)}; got {name!r}") from None
