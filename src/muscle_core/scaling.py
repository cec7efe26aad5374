"""The musculoskeletal Reynolds number and the nondimensional chain (eq. nondim_final).

With u_hat = u / L_opt, x_hat = x / L_opt, t_hat = eps0 t and F_hat = F / F0, the PDE
rho_{0,L} u_tt = F_x becomes

    Re_MSK u_hat_tt = F_hat_x,   Re_MSK = rho0 L_opt^2 eps0^2 / sigma0,

so two muscles with equal Re_MSK (and equal curves, N, lambda_M and perturbation) follow
the same nondimensional trajectory, whatever their size or speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .chain import SimulationResult

__all__ = ["NondimensionalRun", "nondimensionalise", "re_msk"]


def re_msk(density: float, length: float, eps0: float, sigma0: float) -> float:
    """Re_MSK = rho0 L_opt^2 eps0^2 / sigma0 (dimensionless); SI inputs.

    rho0 in kg/m^3, L_opt in m, eps0 in 1/s, sigma0 in Pa. About 0.012 for the paper's
    muscle (1060 kg/m^3, 0.3 m, 5 1/s, 200 kPa).
    """
    for name, v in (("density", density), ("length", length), ("eps0", eps0), ("sigma0", sigma0)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0; got {v}")
    return density * length**2 * eps0**2 / sigma0


@dataclass(frozen=True)
class NondimensionalRun:
    """A simulation in the paper's nondimensional variables.

    t_hat = eps0 t; stretch (already dimensionless); u_hat = u_i / L_opt at the N - 1
    nodes; force_hat = F / F0.
    """

    t_hat: NDArray[np.float64]
    stretch: NDArray[np.float64]
    u_hat: NDArray[np.float64]
    force_hat: NDArray[np.float64]
    re_msk: float


def nondimensionalise(result: SimulationResult) -> NondimensionalRun:
    """Rescale a run to (t_hat, u_hat, F_hat); node displacements come from the stretches.

    u_i = l_s sum_{j <= i} (l_j - lambda_M), so u_hat_i = sum_{j <= i} (l_j - lambda_M) / N.
    """
    chain = result.chain
    mu = chain.muscle
    n = chain.segments
    u_hat = np.cumsum(result.stretch[:, :-1] - chain.lambda_m, axis=1) / n
    return NondimensionalRun(
        t_hat=result.t * mu.eps0,
        stretch=result.stretch,
        u_hat=u_hat,
        force_hat=result.force / mu.f0,
        re_msk=mu.re_msk,
    )
