"""The isometric chain: N contractile segments and N - 1 point masses at fixed length.

Paper, eqs. odes_hill_only / odes_hill_stabilized:

    m_i u_i'' = F(l_{i+1}, e_{i+1}) - F(l_i, e_i),   i = 1 .. N - 1,
    l_i = lambda_M + (u_i - u_{i-1}) / l_s,   e_i = (d l_i / dt) / eps0,   u_0 = u_N = 0,

with l_s = L_opt / N and m_i = m / (N - 1). The initial perturbation follows
docs/design.md ("Perturbation"): u_i(0) = eta_i l_s,
eta = default_rng(seed).uniform(-a, a, N - 1), velocities zero.

The integrator works on the scaled state x_i = u_i / l_s, w_i = v_i / (l_s eps0),
interleaved as (x_1, w_1, x_2, w_2, ...), so that the Jacobian is banded with three
sub- and two super-diagonals, whatever N. ``model="overdamped"`` drops inertia (the
Re_MSK -> 0 limit, :mod:`muscle_core.overdamped`); :func:`muscle_core.results.simulate`
runs either.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np
import param
from numpy.typing import NDArray

from .integrate import LBAND, UBAND, Integration, integrate
from .kernels import Run, chain_rhs, chain_rodas3, chain_slopes
from .muscle import HillForce, Muscle
from .runcontrol import Status, Watch

__all__ = [
    "ATOL_SCALE",
    "DEFAULT_RTOL",
    "MAX_SEGMENTS",
    "Chain",
    "ChainODE",
    "banded_jacobian",
    "atol_for",
    "chain_gain",
    "default_atol",
    "solve_inertial",
]

Array = NDArray[np.float64]

#: largest chain that :func:`simulate` integrates; the closed-form spectra go to 10^6
MAX_SEGMENTS = 100_000
MAX_SEGMENTS_SPECTRUM = 1_000_000
#: default relative tolerance of the inertial chain
DEFAULT_RTOL = 1e-4
#: default absolute tolerances on (x_i, w_i), the scaled displacements (units of stretch)
#: and velocities (units of normalised strain rate), per unit of rtol and of the
#: perturbation amplitude a: atol = rtol a ATOL_SCALE (1e-7 and 1e-5 at the defaults)
ATOL_SCALE = (0.1, 10.0)


class Chain(param.Parameterized):
    """The isometric chain experiment of the paper (its Section 2.1), SI units."""

    muscle = param.ClassSelector(
        class_=Muscle,
        default=Muscle(),
        instantiate=True,
        allow_None=False,
        doc="Material and physical constants.",
    )
    lambda_m = param.Number(1.15, bounds=(0.4, 1.8), doc="Whole-muscle stretch lambda_M.")
    segments = param.Integer(
        17,
        bounds=(3, MAX_SEGMENTS_SPECTRUM),
        doc=f"Number of segments N (simulations take at most {MAX_SEGMENTS}).",
    )
    perturbation = param.Number(
        0.01,
        bounds=(0.0, 0.1),
        inclusive_bounds=(False, True),
        doc="Amplitude a of the initial displacements, in units of l_s.",
    )
    seed = param.Integer(0, bounds=(0, 2**32 - 1), doc="Seed of the initial perturbation.")
    t_end = param.Number(
        6.0, bounds=(0.0, 1e4), inclusive_bounds=(False, True), doc="Muscle time to run, s."
    )
    frames = param.Integer(201, bounds=(2, 100_001), doc="Number of stored output times.")
    model = param.Selector[str](
        default="inertial", objects=["inertial", "overdamped"], doc="With or without inertia."
    )

    def __init__(self, muscle: Muscle | None = None, **params: object) -> None:
        super().__init__(muscle=muscle if muscle is not None else Muscle(), **params)

    @property
    def segment_length(self) -> float:
        """Optimal segment length l_s, m (:meth:`Muscle.segment_length`)."""
        return self.muscle.segment_length(self.segments)

    @property
    def node_mass(self) -> float:
        """Point mass m_i, kg (:meth:`Muscle.node_mass`)."""
        return self.muscle.node_mass(self.segments)

    def initial_displacement(self) -> Array:
        """eta_i = u_i(0) / l_s, exactly ``default_rng(seed).uniform(-a, a, N - 1)``."""
        rng = np.random.default_rng(self.seed)
        return rng.uniform(-self.perturbation, self.perturbation, self.segments - 1)

    def initial_stretch(self) -> Array:
        eta = np.concatenate(([0.0], self.initial_displacement(), [0.0]))
        return self.lambda_m + np.diff(eta)


def chain_gain(muscle: Muscle, segments: int) -> float:
    """g = F0 / (m_i l_s eps0), 1/s: the gain of the scaled chain's force differences.

    m_i = m / (N - 1) and l_s = L_opt / N (docs/design.md, "Mass and Re_MSK"). Each
    constant may lie in its range while the product does not fit a float (L_opt =
    1e-300 m makes m_i l_s underflow to 0); ValueError names the constants then, so
    nothing downstream divides by zero or integrates infinities.
    """
    scale = (muscle.mass / (segments - 1)) * (muscle.length / segments) * muscle.eps0
    gain = muscle.f0 / scale if scale > 0.0 else math.inf
    if not (math.isfinite(gain) and gain > 0.0):
        raise ValueError(
            "f0, length, density, sigma0 and eps0 give a chain that floating point cannot "
            f"hold: m_i l_s eps0 = {scale:.3g} kg m/s and F0 / (m_i l_s eps0) = {gain:.3g} "
            f"at N = {segments}; choose constants nearer the paper's muscle"
        )
    return gain


class ChainODE:
    """Right-hand side and analytic banded Jacobian of the scaled inertial chain.

    State y = (x_1, w_1, ..., x_{N-1}, w_{N-1}); t in seconds.
        dx_i/dt = eps0 w_i,   dw_i/dt = g (F_{i+1} - F_i) / F0,   g = F0 / (m_i l_s eps0).

    ``compiled``: evaluate the right-hand side and the Jacobian's slopes with
    :mod:`.kernels` where it applies (the sfu curves, numba installed); False keeps the
    numpy reference path.
    """

    def __init__(self, chain: Chain, *, compiled: bool = True) -> None:
        mu = chain.muscle
        self.n = chain.segments
        self.size = 2 * (self.n - 1)
        self.lambda_m = chain.lambda_m
        self.eps0 = mu.eps0
        self.f0 = mu.f0
        self.gain = chain_gain(mu, self.n)
        self.hill = HillForce(mu)
        self._pad = np.zeros(2 * self.n + 2)
        # the same formulas compiled, for the sfu curves (kernels; None: numpy below)
        self._compiled = chain_rhs(mu, self.lambda_m, self.eps0, self.gain) if compiled else None
        self._slopes = chain_slopes(mu, self.lambda_m, self.gain) if compiled else None
        self._muscle = mu if compiled else None

    @cached_property
    def rodas3(self) -> Run | None:
        """The whole run compiled (method "rodas3"), or None; compiled on first use."""
        if self._muscle is None:
            return None
        return chain_rodas3(self._muscle, self.lambda_m, self.eps0, self.gain)

    # -- helpers ---------------------------------------------------------------------
    def stretch_rate(self, y: Array) -> tuple[Array, Array]:
        """Stretch l_i and normalised strain rate e_i of every segment (length N)."""
        p = self._pad
        p[2:-2] = y
        lam = p[2::2] - p[0:-2:2]
        lam += self.lambda_m
        e = p[3::2] - p[1:-2:2]
        return lam, e

    # -- right-hand side and Jacobian ----------------------------------------------------
    def rhs(self, t: float, y: Array, out: Array | None = None) -> Array:
        if out is None:
            out = np.empty(self.size)
        if self._compiled is not None:
            self._compiled(y, out)
            return out
        p = self._pad
        p[2:-2] = y
        lam = p[2::2] - p[0:-2:2]
        lam += self.lambda_m
        f = self.hill(lam, p[3::2] - p[1:-2:2])
        np.multiply(y[1::2], self.eps0, out=out[0::2])
        f *= self.gain
        np.subtract(f[1:], f[:-1], out=out[1::2])
        return out

    def jac_banded(self, t: float, y: Array) -> Array:
        """Analytic Jacobian in LAPACK banded layout: ``ab[UBAND + i - j, j] = J[i, j]``.

        Row 2i is dx_i/dt = eps0 w_i; row 2i+1 is dw_i/dt = g (F_{i+1} - F_i), where
        segment i+1 depends on (x_{i+1} - x_i, w_{i+1} - w_i) and segment i on
        (x_i - x_{i-1}, w_i - w_{i-1}). K = dF/dl and C = dF/de per segment.
        """
        if self._slopes is not None:
            k, c = np.empty(self.n), np.empty(self.n)
            self._slopes(y, k, c)  # already times the gain
            return banded_jacobian(self.eps0, k, c, self.n - 1)
        lam, e = self.stretch_rate(y)
        _, k, c = self.hill.with_slopes(lam, e)
        return banded_jacobian(self.eps0, self.gain * k, self.gain * c, self.n - 1)


def banded_jacobian(eps0: float, k: Array, c: Array, nodes: int) -> Array:
    """Jacobian of an interleaved chain of nodes in LAPACK banded layout, ab[UBAND + i - j, j].

    The state is (x_1, w_1, ..., x_M, w_M), M = ``nodes``, with dx_i/dt = eps0 w_i and
    dw_i/dt = F_{i+1} - F_i: segment i lies left of node i, segment i+1 right of it, and
    each segment's force depends on the differences of its end nodes' x and w. ``k`` and
    ``c`` are the segments' dF/dl and dF/de times the chain's gain: M + 1 of them when
    both ends are fixed (the isometric chain), M when the last node is pulled by a load
    that does not depend on the state (the moving-end chain of Claim 1).
    """
    right_k, right_c = np.zeros(nodes), np.zeros(nodes)
    right_k[: k.size - 1], right_c[: c.size - 1] = k[1 : nodes + 1], c[1 : nodes + 1]
    ab = np.zeros((LBAND + UBAND + 1, 2 * nodes))
    ab[1, 1::2] = eps0  # dx_i/dw_i
    ab[3, 0::2] = -(right_k + k[:nodes])  # dw_i/dx_i
    ab[2, 1::2] = -(right_c + c[:nodes])  # dw_i/dw_i
    ab[1, 2::2] = k[1:nodes]  # dw_i/dx_{i+1}
    ab[0, 3::2] = c[1:nodes]  # dw_i/dw_{i+1}
    ab[5, 0:-2:2] = k[1:nodes]  # dw_i/dx_{i-1}
    ab[4, 1:-2:2] = c[1:nodes]  # dw_i/dw_{i-1}
    return ab


def _frames(ode: ChainODE, y: Array) -> tuple[Array, Array]:
    """Stretches and strain rates of every stored frame from the scaled states."""
    x, w = y[:, 0::2], y[:, 1::2]
    zero = np.zeros((y.shape[0], 1))
    lam = np.diff(np.hstack([zero, x, zero]), axis=1)
    lam += ode.lambda_m
    return lam, np.diff(np.hstack([zero, w, zero]), axis=1)


def default_atol(chain: Chain, rtol: float) -> tuple[float, float]:
    """Absolute tolerances (on x_i, on w_i) that scale with rtol and the perturbation.

    A fixed absolute tolerance is as large as a small perturbation (a = 1e-6 against
    1e-6 on positions solves noise), and keeps rtol from tightening the answer. Scaled
    by a, the linear phase of every amplitude is solved alike (the linearised chain is
    scale-invariant); scaled by rtol, rtol alone sets the accuracy. ``x_i`` errors reach
    the stretches directly, ``w_i`` errors only through an integral over the step,
    hence the looser factor on velocities.
    """
    return atol_for(chain.perturbation, rtol)


def atol_for(amplitude: float, rtol: float) -> tuple[float, float]:
    """(atol on x_i, atol on w_i) = rtol amplitude ATOL_SCALE: :func:`default_atol`'s rule."""
    scale = rtol * amplitude
    return scale * ATOL_SCALE[0], scale * ATOL_SCALE[1]


def solve_inertial(
    chain: Chain,
    *,
    method: str = "cvode",
    rtol: float = DEFAULT_RTOL,
    atol: float | None = None,
    watch: Watch | None = None,
) -> tuple[Integration, Array, Array]:
    """Integrate the inertial chain; (the solver's outcome, stretches, strain rates).

    Options as :func:`muscle_core.results.simulate`, which checks them and wraps this in
    a SimulationResult; ``watch`` holds the run's budget. A solver failure does not
    raise: the outcome says why.
    """
    ode = ChainODE(chain)
    t_eval = np.linspace(0.0, chain.t_end, chain.frames)
    y0 = np.zeros(ode.size)
    y0[0::2] = chain.initial_displacement()
    if atol is None:
        tol = np.empty(ode.size)
        tol[0::2], tol[1::2] = default_atol(chain, rtol)
    else:
        tol = np.full(ode.size, float(atol))
    try:
        run = integrate(ode, t_eval, y0, method=method, rtol=rtol, atol=tol, watch=watch)
    except (RuntimeError, FloatingPointError) as exc:
        failed = f"solver failed: {exc}"
        run = Integration(t_eval[:1], y0[None, :], Status.FAILED, failed, method, 0, 0, 0)
    lam, rate = _frames(ode, run.y)
    return run, lam, rate
