"""Forces of heterogeneous segments with time-varying activation and the titin element.

For segment i (docs/protocols.md; heterogeneity.py; titin.py), in units of F0,

    F_i = (1 - chi) [s_i a F_A(l~) F_V(e~) + F_P(l~)] + chi F_NH(l~)
          + a k_T (l~ - l~*) + beta e~,               l~ = l_i / r_i,  e~ = e_i / r_i,

the paper's eq. force_hill_plus_bm per segment, plus the titin spring (T1) and a small
parallel damper beta (F0 per unit normalised strain rate). The damper keeps a passive
segment (a = 0, where the Hill force has no velocity dependence) from ringing
undamped at its inertial frequencies; Hill-type models commonly add one for that
reason (Millard et al. 2013, J Biomech Eng 135:021005, "damped equilibrium" model).
With beta = 0 and s = r = 1, k_T = 0 this is :class:`~muscle_core.muscle.HillForce`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .curves import StackedPiecewise
from .muscle import Muscle, force_and_slopes

__all__ = ["DEFAULT_DAMPING", "SegmentForce"]

Array = NDArray[np.float64]

#: default parallel damping beta, F0 per unit normalised strain rate (1.6 % of the sfu
#: active damping F_A(1) F_V'(0) = 6.05 at full activation)
DEFAULT_DAMPING = 0.1


class SegmentForce:
    """F_i / F0 and its exact slopes for arrays of segments (module docstring)."""

    def __init__(
        self,
        muscle: Muscle,
        strength: Array,
        optimal_length: Array,
        *,
        titin_stiffness: float = 0.0,
        damping: float = DEFAULT_DAMPING,
    ) -> None:
        fam = muscle.family
        self.family = fam
        self.active, self.passive, self.velocity = fam.active, fam.passive, fam.velocity
        self.base = muscle.base
        self.chi = float(muscle.chi_bm)
        self.level = float(muscle.activation)
        self.strength = np.asarray(strength, dtype=float)
        self.inv_r = 1.0 / np.asarray(optimal_length, dtype=float)
        self.uniform_r = bool(np.all(self.inv_r == 1.0))
        self.titin = float(titin_stiffness)
        self.beta = float(damping)
        self._stacked = None
        if fam.velocity.piecewise is not None and fam.passive.piecewise is not None:
            self._stacked = StackedPiecewise(fam.velocity.piecewise, fam.passive.piecewise)

    def _scaled(self, lam: Array, e: Array) -> tuple[Array, Array]:
        if self.uniform_r:
            return lam, e
        return lam * self.inv_r, e * self.inv_r

    def __call__(self, lam: Array, e: Array, a: float, attached: Array | None = None) -> Array:
        """F / F0 at stretches l, normalised strain rates e, activation a (times the
        muscle's own level) and titin binding points l* (unscaled stretches)."""
        x, y = self._scaled(lam, e)
        act = a * self.level
        if self._stacked is not None:
            fv, fp = self._stacked.values(y, x)
        else:
            fv, fp = self.velocity.value(y), self.passive.value(x)
        f = self.active.value(x)
        f *= fv
        f *= self.strength * act
        f += fp
        if self.chi:
            f *= 1.0 - self.chi
            f += self.chi * self.base(x)
        if self.titin and act and attached is not None:
            f += (act * self.titin) * (lam - attached) * self.inv_r
        if self.beta:
            f += self.beta * y
        return f

    def with_slopes(
        self, lam: Array, e: Array, a: float, attached: Array | None = None
    ) -> tuple[Array, Array, Array]:
        """(F, dF/dl, dF/de) / F0, derivatives with respect to the unscaled l and e.

        The Hill and base parts are muscle.force_and_slopes on the segment's own stretch
        and rate with activation s_i a; the chain rule through l~ = l / r gives the 1/r.
        """
        x, y = self._scaled(lam, e)
        act = a * self.level
        f, k, c = force_and_slopes(
            self.family, self.base, x, y, chi=self.chi, activation=self.strength * act
        )
        if self.titin and act and attached is not None:
            f += (act * self.titin) * (lam - attached) * self.inv_r
            k += act * self.titin
        if self.beta:
            f += self.beta * y
            c += self.beta
        return f, k * self.inv_r, c * self.inv_r

    def rest_stretches(self, lambda_m: float) -> Array:
        """Stretches l_i at which the relaxed segments (a = 0) are at rest at muscle
        length lambda_m: (E1) of equilibria.py with a = 0, in closed form.

        A relaxed segment at rest carries G(l~_i), G = (1 - chi) F_P + chi F_NH: one
        curve for every segment, as s_i scales the active force only. Where G increases,
        equal tensions mean equal l~_i, so l_i = r_i x with x = N lambda_m / sum r_i.
        Where G is flat (F_P = 0 up to its slack stretch x_s, and chi = 0), every chain
        with all l~_i <= x_s is at rest; this takes the one nearest the uniform chain,
        l_i = min(level, r_i x_s) with sum l_i = N lambda_m. It is the uniform chain
        wherever that is at rest, and the two cases meet at x = x_s.
        """
        n = self.inv_r.size
        if self.uniform_r:
            return np.full(n, float(lambda_m))
        r = 1.0 / self.inv_r
        total = n * float(lambda_m)
        x = total / r.sum()
        slack = self.passive.slack
        if self.chi or slack is None or x >= slack:
            return r * x
        # water-filling: the level where sum_i min(level, cap_i) = total; below the k-th
        # smallest cap, the k smaller ones are full and the others share the rest
        cap = r * slack
        srt = np.sort(cap)
        full = np.concatenate(([0.0], np.cumsum(srt)[:-1]))
        level = (total - full) / (n - np.arange(n))
        fits = level <= srt
        if not fits.any():  # x within round-off of x_s: every segment at its cap
            return r * x
        return np.minimum(level[int(np.argmax(fits))], cap)

    def unloaded(self, lam: Array, a: float, attached: Array | None) -> Array:
        """(1 - chi) F_P + F_T: the titin-borne passive force, which (T1) assumes >= 0."""
        x = lam * self.inv_r
        out = (1.0 - self.chi) * self.passive.value(x)
        if self.titin and a and attached is not None:
            out += a * self.level * self.titin * (lam - attached) * self.inv_r
        return out
