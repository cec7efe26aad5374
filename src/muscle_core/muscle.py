"""The muscle force F(lambda, eps_dot) and its static force-length curve.

Paper, eqs. Hill_force_stability and force_hill_plus_bm, with an activation a:

    F(l, e) = F0 { (1 - chi_BM) [a F_A(l) F_V(e) + F_P(l)] + chi_BM F_NH(l) }

``l`` is stretch, ``e`` the paper's normalised strain rate (d l/dt) / eps0. Also here:
the total force-length curve at e = 0, its dip (where it falls), the smallest chi_BM that
removes every negative slope on l >= 1, and the part of a dip below l = 1, where F_NH is
zero and no chi_BM can help.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import param
from numpy.typing import ArrayLike, NDArray

from .curves import FAMILIES, CurveFamily, StackedPiecewise, get_family
from .kernels import static_slope
from .material import LAME_CONVENTIONS, NeoHookean

__all__ = [
    "CriticalChi",
    "HillForce",
    "Muscle",
    "StaticCurve",
    "force_and_slopes",
    "negative_intervals",
    "re_msk",
]

Array = NDArray[np.float64]

# Resolution of the scan that locates sign changes of the slope before refinement
# (spacing ~3e-4 in stretch on the usual domains; a dip narrower than that is missed).
_SCAN_POINTS = 4001


def re_msk(density: float, length: float, eps0: float, sigma0: float) -> float:
    """Re_MSK = rho0 L_opt^2 eps0^2 / sigma0 (dimensionless, eq. nondim_final); SI inputs.

    rho0 in kg/m^3, L_opt in m, eps0 in 1/s, sigma0 in Pa. About 0.012 for the paper's
    muscle (1060 kg/m^3, 0.3 m, 5 1/s, 200 kPa): the chain is heavily overdamped.
    """
    for name, v in (("density", density), ("length", length), ("eps0", eps0), ("sigma0", sigma0)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0; got {v}")
    return density * length**2 * eps0**2 / sigma0


class Muscle(param.Parameterized):
    """Material and physical constants of one Hill-type muscle (SI units).

    Defaults are the paper's muscle: L_opt = 0.3 m, F0 = 525 N, eps0 = 5 1/s,
    sigma0 = 200 kPa, kappa = 1 MPa (kappa/sigma0 = 5), nu = 0.499, and rho0 =
    1060 kg/m^3 (docs/design.md, "Mass and Re_MSK": the paper gives no density).
    """

    curves = param.Selector[str](default="sfu", objects=list(FAMILIES), doc="Curve family.")
    activation = param.Number(1.0, bounds=(0.0, 1.0), doc="Activation a, dimensionless.")
    chi_bm = param.Number(0.0, bounds=(0.0, 1.0), doc="Base-material fraction chi_BM.")
    kappa_ratio = param.Number(
        5.0, bounds=(0.0, 1e4), inclusive_bounds=(False, True), doc="kappa / sigma0."
    )
    nu = param.Number(
        0.499, bounds=(-1.0, 0.5), inclusive_bounds=(False, False), doc="Poisson's ratio."
    )
    lame = param.Selector[str](default="paper", objects=list(LAME_CONVENTIONS), doc="Lamé form.")
    f0 = param.Number(
        525.0, bounds=(0.0, 1e5), inclusive_bounds=(False, True), doc="Max isometric force F0, N."
    )
    length = param.Number(
        0.3, bounds=(0.0, 10.0), inclusive_bounds=(False, True), doc="Optimal length L_opt, m."
    )
    eps0 = param.Number(
        5.0, bounds=(0.0, 1e3), inclusive_bounds=(False, True), doc="Max strain rate eps0, 1/s."
    )
    sigma0 = param.Number(
        2e5, bounds=(0.0, 1e8), inclusive_bounds=(False, True), doc="Max isometric stress, Pa."
    )
    density = param.Number(
        1060.0, bounds=(0.0, 1e5), inclusive_bounds=(False, True), doc="Density rho0, kg/m^3."
    )

    def with_(self, **changes: Any) -> Muscle:
        """A new muscle with this one's settings except ``changes`` (e.g. ``chi_bm=0.0``)."""
        values = {k: v for k, v in self.param.values().items() if k != "name"}
        values.update(changes)
        return Muscle(**values)

    # ---- derived quantities --------------------------------------------------------
    @property
    def family(self) -> CurveFamily:
        return get_family(self.curves)

    @property
    def base(self) -> NeoHookean:
        return NeoHookean(self.kappa_ratio, self.nu, self.lame)

    @property
    def csa(self) -> float:
        """Cross-sectional area F0 / sigma0, m^2."""
        return self.f0 / self.sigma0

    @property
    def mass(self) -> float:
        """Muscle mass m = rho0 CSA L_opt, kg."""
        return self.density * self.csa * self.length

    def segment_length(self, segments: int) -> float:
        """Optimal length l_s = L_opt / N of one of ``segments`` segments in series, m."""
        return self.length / segments

    def node_mass(self, segments: int) -> float:
        """Point mass m_i = m / (N - 1) between ``segments`` segments (eq. odes_hill_only), kg."""
        return self.mass / (segments - 1)

    @property
    def re_msk(self) -> float:
        """Musculoskeletal Reynolds number rho0 L_opt^2 eps0^2 / sigma0 (eq. nondim_final)."""
        return re_msk(self.density, self.length, self.eps0, self.sigma0)

    # ---- the force -------------------------------------------------------------------
    def force_and_derivatives(
        self, stretch: ArrayLike, rate: ArrayLike
    ) -> tuple[Array, Array, Array]:
        """(F, dF/dl, dF/de) in newtons at stretch l and normalised strain rate e."""
        f, k, c = HillForce(self).with_slopes(
            np.asarray(stretch, dtype=float), np.asarray(rate, dtype=float)
        )
        return self.f0 * f, self.f0 * k, self.f0 * c

    def force(self, stretch: ArrayLike, rate: ArrayLike = 0.0) -> Array:
        """F(l, e) in newtons (eq. force_hill_plus_bm, times activation)."""
        return self.force_and_derivatives(stretch, rate)[0]

    def static_curve(self, stretch: ArrayLike | None = None) -> StaticCurve:
        """The force-length curve at e = 0, by component, in units of F0."""
        lo, hi = self.family.domain
        lam = np.linspace(lo, hi, 701) if stretch is None else np.asarray(stretch, float)
        fam, chi, a = self.family, self.chi_bm, self.activation
        fv0 = float(fam.velocity(0.0))
        return StaticCurve(
            stretch=lam,
            active=(1.0 - chi) * a * fv0 * fam.active(lam),
            passive=(1.0 - chi) * fam.passive(lam),
            base=chi * self.base(lam),
        )

    def stiffness(self, stretch: ArrayLike) -> Array:
        """dF/dl at e = 0 in newtons: the stiffness that decides stability."""
        return self.force_and_derivatives(stretch, 0.0)[1]

    def damping(self, stretch: ArrayLike) -> Array:
        """dF/de at e = 0 in newtons; divide by eps0 for N s."""
        return self.force_and_derivatives(stretch, 0.0)[2]

    # ---- dips and the critical base-material fraction -----------------------------------
    def static_slope(self) -> Callable[[ArrayLike], Array]:
        """x -> dF/dl (x, 0) / F0, bound once to this setting (for scans and root finding).

        Compiled for the sfu curves (:func:`.kernels.static_slope`, equal to this numpy
        definition to rounding); the numpy path for the other families and without numba.
        """
        compiled = static_slope(self)
        if compiled is not None:
            return compiled
        hill = HillForce(self)

        def slope(x: ArrayLike) -> Array:
            lam = np.asarray(x, dtype=float)
            return hill.with_slopes(lam, np.zeros_like(lam))[1]

        return slope

    def dips(self) -> list[tuple[float, float]]:
        """Intervals of the family's domain where the static curve falls (dF/dl < 0)."""
        return negative_intervals(self.static_slope(), *self.family.domain)

    def negative_damping(self) -> list[tuple[float, float]]:
        """Intervals of the family's domain where dF/de < 0 at e = 0 (where a F_A < 0).

        There the linearised chain has negative damping: it is unstable although the
        curve may rise (the edge artefacts of the published sfu fit near 0.4 and 1.7).
        """
        return negative_intervals(self.damping, *self.family.domain)

    def dip(self) -> tuple[float, float] | None:
        """The widest dip interval, or None if the curve never falls."""
        d = self.dips()
        return max(d, key=lambda iv: iv[1] - iv[0]) if d else None

    def critical_chi(self) -> CriticalChi:
        """Smallest chi_BM that removes every negative slope on l >= 1.

        For a Hill slope H'(l) < 0 and base slope N'(l) > 0, the mixed slope
        (1 - chi) H' + chi N' is >= 0 iff chi >= -H' / (N' - H'). The critical value is
        the largest such bound over l >= 1; ``stretch`` is where it binds. The other
        settings (curves, activation, kappa_ratio, nu, lame) are this muscle's.
        """
        pure = self.with_(chi_bm=0.0)
        base = pure.base
        _lo, hi = self.family.domain
        below = [(a, min(b, 1.0)) for a, b in pure.dips() if a < 1.0]

        hill_slope = pure.static_slope()

        def bound(x: ArrayLike) -> Array:
            h = hill_slope(x)
            n = base.derivative(x)
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(h < 0.0, -h / (n - h), 0.0)

        top = max(hi, 1.0)
        grid = np.linspace(1.0, top, _SCAN_POINTS)
        b = bound(grid)
        k = int(np.argmax(b))
        if b[k] <= 0.0:
            return CriticalChi(0.0, None, below)
        left, right = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        from scipy.optimize import minimize_scalar

        res = minimize_scalar(
            lambda x: -float(bound(x)),
            bounds=(left, right),
            method="bounded",
            options={"xatol": 1e-12},
        )
        x_star, chi = (float(res.x), -float(res.fun)) if -res.fun > b[k] else (grid[k], b[k])
        return CriticalChi(float(chi), float(x_star), below)


class HillForce:
    """F / F0 of one muscle setting, for hot loops (eq. force_hill_plus_bm over F0).

        F / F0 = (1 - chi) [a F_A(l) F_V(e) + F_P(l)] + chi F_NH(l)
               = H(l) + A(l) F_V(e),   H = (1 - chi) F_P + chi F_NH,   A = (1 - chi) a F_A.

    It holds the curve objects and constants, so a right-hand side pays no parameter
    look-ups, and evaluates F_V and F_P in one stacked pass when both are piecewise.
    """

    def __init__(self, muscle: Muscle) -> None:
        fam = muscle.family
        self.family = fam
        self.active, self.passive, self.velocity = fam.active, fam.passive, fam.velocity
        self.base = muscle.base
        self.chi, self.activation = float(muscle.chi_bm), float(muscle.activation)
        self._stacked = None
        if fam.velocity.piecewise is not None and fam.passive.piecewise is not None:
            self._stacked = StackedPiecewise(fam.velocity.piecewise, fam.passive.piecewise)

    def __call__(self, lam: Array, e: Array) -> Array:
        """F / F0 for 1-D arrays of stretch and normalised strain rate."""
        if self._stacked is not None:
            fv, fp = self._stacked.values(e, lam)
        else:
            fv, fp = self.velocity.value(e), self.passive.value(lam)
        f = self.active.value(lam)
        f *= fv
        if self.activation != 1.0:
            f *= self.activation
        f += fp
        if self.chi:
            f *= 1.0 - self.chi
            f += self.chi * self.base(lam)
        return f

    def with_slopes(self, lam: Array, e: Array) -> tuple[Array, Array, Array]:
        """(F, dF/dl, dF/de) / F0."""
        return force_and_slopes(
            self.family, self.base, lam, e, chi=self.chi, activation=self.activation
        )

    def split(self, lam: Array) -> tuple[Array, Array]:
        """(H, A) with F / F0 = H + A F_V(e): the overdamped balance inverts F_V."""
        h = (1.0 - self.chi) * self.passive.value(lam) + self.chi * self.base(lam)
        return h, (1.0 - self.chi) * self.activation * self.active.value(lam)


def force_and_slopes(
    family: CurveFamily,
    base: NeoHookean,
    stretch: ArrayLike,
    rate: ArrayLike,
    *,
    chi: ArrayLike,
    activation: ArrayLike,
    base_scale: ArrayLike = 1.0,
) -> tuple[Array, Array, Array]:
    """F, K = dF/dl and C = dF/de over F0 (eq. force_hill_plus_bm with activation a).

        F / F0 = (1 - chi) [a F_A(l) F_V(e) + F_P(l)] + chi s F_NH(l)
        K / F0 = (1 - chi) [a F_A'(l) F_V(e) + F_P'(l)] + chi s F_NH'(l)
        C / F0 = (1 - chi) a F_A(l) F_V'(e)

    Every argument broadcasts against the others, and each curve is evaluated once on
    ``stretch`` and ``rate``, so a map over (a, kappa, chi, l) is broadcasting only.
    ``s = base_scale`` multiplies the base material's slope: F_NH is linear in
    kappa/sigma0 (eq. force_neohookean), so a map over kappa passes the base of
    kappa/sigma0 = 1 and the kappa values here; 1 keeps ``base`` as it is.
    """
    fa, dfa = family.active.value_and_derivative(stretch)
    fp, dfp = family.passive.value_and_derivative(stretch)
    fv, dfv = family.velocity.value_and_derivative(rate)
    fn, dfn = base.value_and_derivative(stretch)
    x, a = np.asarray(chi, dtype=float), np.asarray(activation, dtype=float)
    hill, mix = 1.0 - x, x * np.asarray(base_scale, dtype=float)
    f = hill * (a * fa * fv + fp) + mix * fn
    k = hill * (a * dfa * fv + dfp) + mix * dfn
    c = hill * a * fa * dfv
    return f, k, c


@dataclass(frozen=True)
class StaticCurve:
    """Components of F(l, 0) / F0, each already weighted by chi_BM and activation."""

    stretch: Array
    active: Array
    passive: Array
    base: Array
    total: Array = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "total", self.active + self.passive + self.base)


@dataclass(frozen=True)
class CriticalChi:
    """Result of :meth:`Muscle.critical_chi`.

    chi : the smallest chi_BM that leaves no negative slope on l >= 1 (0 if none).
    stretch : the stretch where that bound is attained (None if there is no dip).
    unremovable : parts of the chi_BM = 0 dip below l = 1; F_NH is zero there, so no
        chi_BM removes them.
    """

    chi: float
    stretch: float | None
    unremovable: list[tuple[float, float]]

    @cached_property
    def removes_every_dip(self) -> bool:
        return not self.unremovable


def negative_intervals(
    fn: Callable[[ArrayLike], Array], lo: float, hi: float, scan: int = _SCAN_POINTS
) -> list[tuple[float, float]]:
    """Maximal sub-intervals of [lo, hi] where the vectorised ``fn`` < 0.

    A scan of ``scan`` values finds the sign changes; a vectorised bisection refines
    all of them at once to 1e-13 (a jump is found the same way). An interval narrower
    than the scan's spacing can be missed.
    """
    x = np.linspace(lo, hi, scan)
    neg = fn(x) < 0.0
    if not neg.any():
        return []
    edges = np.flatnonzero(np.diff(neg.astype(np.int8)))
    # every sign change at once: vectorised bisection to 1e-13 (it also finds a jump)
    a, b = x[edges], x[edges + 1]
    neg_a = neg[edges]
    while a.size and np.max(b - a) > 1e-13:
        m = 0.5 * (a + b)
        same = (fn(m) < 0.0) == neg_a
        a, b = np.where(same, m, a), np.where(same, b, m)
    # report the last (first) point verified negative: a dip never overreaches its edge
    roots = np.where(neg_a, a, b)
    points = [lo, *roots.tolist(), hi]
    state = [bool(neg[0])] + [not bool(neg[i]) for i in edges]
    return [
        (float(points[j]), float(points[j + 1]))
        for j, s in enumerate(state)
        if s and points[j + 1] - points[j] > 1e-9
    ]
