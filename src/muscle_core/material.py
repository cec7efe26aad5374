"""The Neo-Hookean base material of the stabilised model (paper, eq. force_neohookean).

    F_NH(l) / F0 = (kappa / sigma0) (L_mu l + (L_lam log l - L_mu) / l)   for l >= 1,
                   0                                                       otherwise,

with the non-dimensional Lamé parameters L_mu = 1 / (2 (1 + nu)) and

    L_lam = nu / ((1 - nu)(1 - 2 nu))   as printed in the paper (``lame="paper"``), or
    L_lam = nu / ((1 + nu)(1 - 2 nu))   the usual form (``lame="standard"``).

The paper's conclusion (chi_BM = 0.0015 removes the dip) holds with the printed form,
which is therefore the default. F_NH is zero below l = 1, so it cannot stiffen a muscle
that is shorter than optimal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LAME_CONVENTIONS", "NeoHookean"]

LAME_CONVENTIONS = ("paper", "standard")


@dataclass(frozen=True)
class NeoHookean:
    """F_NH / F0 as a function of stretch, with its exact derivative.

    Parameters
    ----------
    kappa_ratio : bulk modulus over maximum isometric stress, kappa / sigma0 (> 0).
    nu : Poisson's ratio, in (-1, 0.5).
    lame : ``"paper"`` (as printed, default) or ``"standard"``.
    """

    kappa_ratio: float = 5.0
    nu: float = 0.499
    lame: str = "paper"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.kappa_ratio) and self.kappa_ratio > 0):
            raise ValueError(f"kappa_ratio must be a finite number > 0; got {self.kappa_ratio}")
        if not (np.isfinite(self.nu) and -1.0 < self.nu < 0.5):
            raise ValueError(f"nu must be in (-1, 0.5); got {self.nu}")
        if self.lame not in LAME_CONVENTIONS:
            raise ValueError(
                f"lame must be one of {', '.join(LAME_CONVENTIONS)}; got {self.lame!r}"
            )

    @property
    def lame_mu(self) -> float:
        """L_mu = 1 / (2 (1 + nu))."""
        return 1.0 / (2.0 * (1.0 + self.nu))

    @property
    def lame_lambda(self) -> float:
        """L_lam: (1 - nu) in the denominator as printed, (1 + nu) in the usual form."""
        sign = -1.0 if self.lame == "paper" else 1.0
        return self.nu / ((1.0 + sign * self.nu) * (1.0 - 2.0 * self.nu))

    def __call__(self, stretch: ArrayLike) -> NDArray[np.float64]:
        return self.value_and_derivative(stretch)[0]

    def derivative(self, stretch: ArrayLike) -> NDArray[np.float64]:
        return self.value_and_derivative(stretch)[1]

    def value_and_derivative(
        self, stretch: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(F_NH / F0, d(F_NH / F0)/dl); both zero for l < 1."""
        lam = np.asarray(stretch, dtype=float)
        on = lam >= 1.0
        x = np.where(on, lam, 1.0)
        mu, la, k = self.lame_mu, self.lame_lambda, self.kappa_ratio
        log_x = np.log(x)
        value = k * (mu * x + (la * log_x - mu) / x)
        slope = k * (mu + (la - la * log_x + mu) / (x * x))
        return np.where(on, value, 0.0), np.where(on, slope, 0.0)
