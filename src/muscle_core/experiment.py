"""A chain under a protocol: imposed end displacement lambda_M(t), activation a(t),
heterogeneous segments and the titin stabiliser (docs/protocols.md).

The node positions are X_i = i l_s lambda_M(t) + u_i (u_0 = u_N = 0): u_i is the
displacement from the affine stretch, so the moving end u_N(t) = (lambda_M(t) -
lambda_M(0)) L_opt is imposed exactly. On each piece of the protocol lambda_M is
linear, lambda_M' = v, and with x_i = u_i / l_s and w_i = (du_i/dt) / (l_s eps0) the
paper's eqs. odes_hill_only become

    dx_i/dt = eps0 w_i,    dw_i/dt = g (F_{i+1} - F_i) / F0,    g = F0 / (m_i l_s eps0),
    l_i = lambda_M(t) + x_i - x_{i-1},    e_i = v / eps0 + w_i - w_{i-1},

the isometric chain (chain.py) with a moving offset in stretch and strain rate: the
Jacobian is the same band (three sub-, two super-diagonals), per-segment scaling only
changes its entries. The solver stops at every breakpoint of the protocol and
restarts there. Where v jumps (a kink of lambda_M), ``velocity_jump`` says what the
nodes do:

* ``"inertial"`` (default): they keep their velocities and only the end's jumps, as
  with an ideal motor driving a chain with mass; w_i jumps by -i dv / eps0 and the
  last segment takes the whole jump at first (the naive peer of benchmarks/ does the
  same, integrating through the kink);
* ``"affine"``: every node's velocity jumps by i l_s dv, w continuous: the response of
  a massless chain of equal damping (Re_MSK -> 0), the force-balanced half-sarcomere
  chains of Campbell 2011 and Heidlauf 2017, and the right reading of a table that
  samples a smooth motion (its kinks are interpolation artefacts).

Where a(t) rises from 0 the titin binding points l* are set to the current stretches.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from .chain import atol_for, banded_jacobian, chain_gain
from .heterogeneity import Heterogeneity
from .integrate import Integration, integrate
from .muscle import Muscle
from .protocols import Protocol
from .runcontrol import DEFAULT_MAX_STEPS, Cancel, SolverRecord, Status, Watch
from .segments import DEFAULT_DAMPING, SegmentForce
from .titin import MAX_TITIN_STIFFNESS

__all__ = ["STARTS", "Experiment", "ExperimentODE", "ExperimentResult", "run"]

Array = NDArray[np.float64]

#: largest chain a protocol run takes
MAX_SEGMENTS = 100_000
#: what the nodes do where the imposed end velocity jumps (module docstring)
VELOCITY_JUMPS = ("inertial", "affine")
#: where the segments start (Experiment.initial_displacement)
STARTS = ("rest", "uniform")
#: a split: sorted stretches have a gap wider than this (in units of optimal length)
SPLIT_GAP = 0.1


@dataclass(frozen=True)
class Experiment:
    """One protocol run: the muscle, the chain and what is done to it. SI units.

    heterogeneity : per-segment strength and optimal length (None: uniform).
    titin_stiffness : k_T of eq. (T1), F0 per unit stretch (0: no stabiliser).
    damping : parallel damping beta, F0 per unit normalised strain rate (segments.py).
    perturbation, seed : the initial displacements eta_i l_s of DESIGN.md, added to the
        start (0 allowed: a heterogeneous chain is perturbed by its own heterogeneity).
    velocity_jump : ``"inertial"`` or ``"affine"``: what the nodes do where the end's
        velocity jumps (module docstring).
    start : ``"rest"`` (default) or ``"uniform"``: the segments start where the relaxed
        chain is at rest, or all at the stretch lambda_M(0) (:meth:`initial_displacement`).
    """

    protocol: Protocol
    muscle: Muscle = field(default_factory=Muscle)
    segments: int = 17
    heterogeneity: Heterogeneity | None = None
    titin_stiffness: float = 0.0
    damping: float = DEFAULT_DAMPING
    perturbation: float = 0.0
    seed: int = 0
    frames: int = 201
    velocity_jump: str = "inertial"
    start: str = "rest"

    def __post_init__(self) -> None:
        if self.start not in STARTS:
            raise ValueError(f"start must be one of {', '.join(STARTS)}; got {self.start!r}")
        if self.velocity_jump not in VELOCITY_JUMPS:
            raise ValueError(
                f"velocity_jump must be one of {', '.join(VELOCITY_JUMPS)}; "
                f"got {self.velocity_jump!r}"
            )
        if not (isinstance(self.segments, int | np.integer) and 2 <= self.segments <= MAX_SEGMENTS):
            raise ValueError(
                f"segments must be a whole number in [2, {MAX_SEGMENTS}]; got {self.segments}"
            )
        if self.heterogeneity is not None and self.heterogeneity.segments != self.segments:
            raise ValueError(
                f"heterogeneity has {self.heterogeneity.segments} segments; "
                f"the chain has {self.segments}"
            )
        if not (
            math.isfinite(self.titin_stiffness)
            and 0.0 <= self.titin_stiffness <= MAX_TITIN_STIFFNESS
        ):
            raise ValueError(
                f"titin_stiffness must be a number in [0, {MAX_TITIN_STIFFNESS:g}]; "
                f"got {self.titin_stiffness}"
            )
        if not (math.isfinite(self.damping) and 0.0 <= self.damping <= 10.0):
            raise ValueError(f"damping must be a number in [0, 10]; got {self.damping}")
        if not (math.isfinite(self.perturbation) and 0.0 <= self.perturbation <= 0.1):
            raise ValueError(f"perturbation must be a number in [0, 0.1]; got {self.perturbation}")
        if not (isinstance(self.frames, int | np.integer) and 2 <= self.frames <= 100_001):
            raise ValueError(f"frames must be a whole number in [2, 100001]; got {self.frames}")
        chain_gain(self.muscle, self.segments)  # the constants' chain fits a float

    @property
    def segment_length(self) -> float:
        """Optimal segment length l_s, m (:meth:`Muscle.segment_length`)."""
        return self.muscle.segment_length(self.segments)

    @property
    def node_mass(self) -> float:
        """Point mass m_i, kg (:meth:`Muscle.node_mass`)."""
        return self.muscle.node_mass(self.segments)

    def scales(self) -> tuple[Array, Array]:
        """(s_i, r_i), ones for a uniform chain."""
        if self.heterogeneity is None:
            return np.ones(self.segments), np.ones(self.segments)
        return self.heterogeneity.arrays()

    def initial_displacement(self) -> Array:
        """u_i(0) / l_s: the start, plus eta_i = ``default_rng(seed).uniform(-a, a, N - 1)``
        (DESIGN.md). Zero for a uniform chain, either start, when a = 0.

        ``"rest"``: the muscle is relaxed and at rest before t = 0 (a = 0, no titin
        bound), so its segments start where their passive forces balance
        (:meth:`SegmentForce.rest_stretches`). That is the uniform stretch unless their
        optimal lengths differ. Then, where the passive curve is taut, every segment
        starts at one l~, and optimal lengths alone are no inhomogeneity once it is
        active; where it is slack, the start is the chain nearest the uniform one.

        ``"uniform"``: every segment at lambda_M(0), l~_i = lambda_M(0) / r_i, an
        initial inhomogeneity of the segments' own stretches (Heidlauf et al. 2017's
        initial half-sarcomere lengths), and not at rest: at length CoV 0.3 some draws
        start a segment at l~ = 8-10 under 1e19-1e30 F0 of De Groote's or Thelen's
        passive force, which no solver gets past.
        """
        lam0 = self.protocol.lambda_start
        u = np.zeros(self.segments - 1)
        if self.start == "rest":
            u = np.cumsum(self.forces().rest_stretches(lam0)[:-1] - lam0)
        if self.perturbation == 0.0:
            return u
        rng = np.random.default_rng(self.seed)
        return u + rng.uniform(-self.perturbation, self.perturbation, self.segments - 1)

    def forces(self) -> SegmentForce:
        s, r = self.scales()
        return SegmentForce(
            self.muscle, s, r, titin_stiffness=self.titin_stiffness, damping=self.damping
        )

    def with_protocol(self, protocol: Protocol) -> Experiment:
        return replace(self, protocol=protocol)


class ExperimentODE:
    """Right-hand side and banded Jacobian of one protocol piece (module docstring)."""

    def __init__(self, exp: Experiment) -> None:
        mu = exp.muscle
        self.n = exp.segments
        self.size = 2 * (self.n - 1)
        self.eps0 = mu.eps0
        self.gain = chain_gain(mu, self.n)
        self.force = exp.forces()
        self._pad = np.zeros(2 * self.n + 2)
        self.set_piece(0.0, exp.protocol.lambda_start, 0.0, 0.0, 0.0, None)

    def set_piece(
        self, t0: float, lam0: float, v: float, a0: float, da: float, attached: Array | None
    ) -> None:
        """lambda_M = lam0 + v (t - t0), a = a0 + da (t - t0) on this piece; l* = attached."""
        self.t0, self.lam0, self.v, self.a0, self.da = t0, lam0, v, a0, da
        self.e_offset = v / self.eps0
        self.attached = attached

    def activation(self, t: float) -> float:
        return self.a0 + self.da * (t - self.t0)

    def stretch_rate(self, t: float, y: Array) -> tuple[Array, Array]:
        p = self._pad
        p[2:-2] = y
        lam = p[2::2] - p[0:-2:2]
        lam += self.lam0 + self.v * (t - self.t0)
        e = p[3::2] - p[1:-2:2]
        e += self.e_offset
        return lam, e

    def rhs(self, t: float, y: Array, out: Array | None = None) -> Array:
        lam, e = self.stretch_rate(t, y)
        f = self.force(lam, e, self.activation(t), self.attached)
        if out is None:
            out = np.empty(self.size)
        np.multiply(y[1::2], self.eps0, out=out[0::2])
        f *= self.gain
        np.subtract(f[1:], f[:-1], out=out[1::2])
        return out

    def jac_banded(self, t: float, y: Array) -> Array:
        """chain.banded_jacobian with the per-segment slopes K_i and C_i of this piece."""
        lam, e = self.stretch_rate(t, y)
        _, k, c = self.force.with_slopes(lam, e, self.activation(t), self.attached)
        return banded_jacobian(self.eps0, k * self.gain, c * self.gain, self.n - 1)


@dataclass
class ExperimentResult(SolverRecord):
    """Frames of a protocol run, and the field's measures (docs/protocols.md, "Measures").

    t (frames,), s; stretch, strain_rate (frames, N): l_i and e_i; lambda_m,
    stretch_velocity (d lambda_M/dt, 1/s), activation: the protocol at each frame;
    attached (frames, N): titin binding points l* (NaN before binding); velocity (frames,
    N - 1): absolute node velocities, m/s; success, status, message, solver work as in
    SimulationResult.
    """

    t: Array
    stretch: Array
    strain_rate: Array
    lambda_m: Array
    stretch_velocity: Array
    activation: Array
    attached: Array
    velocity: Array
    success: bool
    status: Status
    message: str
    method: str
    n_steps: int
    n_rhs: int
    n_jac: int
    wall_time: float
    experiment: Experiment = field(repr=False)

    # ---- forces ----------------------------------------------------------------------
    @cached_property
    def force(self) -> Array:
        """Segment forces F_i (N), shape (frames, N)."""
        sf = self.experiment.forces()
        out = np.empty_like(self.stretch)
        for j in range(self.t.size):
            att = None if np.isnan(self.attached[j, 0]) else self.attached[j]
            out[j] = sf(self.stretch[j], self.strain_rate[j], float(self.activation[j]), att)
        return out * self.experiment.muscle.f0

    @property
    def muscle_force(self) -> Array:
        """The whole-muscle force trace: the force on the moving end, F_N(t), N."""
        return self.force[:, -1]

    @property
    def wall_force(self) -> Array:
        """The force on the fixed end, F_1(t), N (equal to F_N up to inertia)."""
        return self.force[:, 0]

    # ---- the field's measures ----------------------------------------------------------
    @property
    def spread(self) -> Array:
        return self.stretch.std(axis=1)

    @property
    def stretch_final(self) -> Array:
        return self.stretch[-1]

    @property
    def cov(self) -> Array:
        """Coefficient of variation of the segment lengths, std / mean x 100 %, per frame
        (Heidlauf et al. 2017, Fig. 10, bottom)."""
        return 100.0 * self.stretch.std(axis=1) / self.stretch.mean(axis=1)

    def split(self, gap: float = SPLIT_GAP) -> dict[str, float | int | bool | None]:
        """When and how far the segments split into a short and a long group.

        A frame is split when the sorted stretches have a gap wider than ``gap``. Returns
        ``split`` (ever), ``time_to_split`` (first such frame, s), and at the last frame
        ``size`` (mean long minus mean short stretch; 0 if not split there),
        ``long_segments`` (how many are in the long group) and ``largest_gap``.
        """
        srt = np.sort(self.stretch, axis=1)
        gaps = np.diff(srt, axis=1)
        widest = gaps.max(axis=1) if gaps.shape[1] else np.zeros(self.t.size)
        over = np.flatnonzero(widest > gap)
        last = srt[-1]
        out: dict[str, float | int | bool | None] = {
            "split": bool(over.size),
            "time_to_split": float(self.t[over[0]]) if over.size else None,
            "largest_gap": float(widest[-1]),
            "size": 0.0,
            "long_segments": 0,
        }
        if widest[-1] > gap:
            k = int(np.argmax(gaps[-1])) + 1
            out["size"] = float(last[k:].mean() - last[:k].mean())
            out["long_segments"] = int(last.size - k)
        return out

    def force_at(self, t: float) -> float:
        """The whole-muscle force (N) interpolated at time t."""
        return float(np.interp(t, self.t, self.muscle_force))

    @property
    def titin_unloaded_min(self) -> float | None:
        """Smallest (1 - chi) F_P + F_T / F0 over segments and frames after binding (titin.py)."""
        exp = self.experiment
        if not exp.titin_stiffness:
            return None
        sf = exp.forces()
        vals = [
            float(sf.unloaded(self.stretch[j], float(self.activation[j]), self.attached[j]).min())
            for j in range(self.t.size)
            if not np.isnan(self.attached[j, 0])
        ]
        return min(vals) if vals else None

    # ---- balances (tests, docs) --------------------------------------------------------
    def node_velocity(self) -> Array:
        """Absolute node velocities dX_i/dt, m/s, shape (frames, N - 1)."""
        return self.velocity

    def kinetic_energy(self) -> Array:
        return 0.5 * self.experiment.node_mass * (self.velocity**2).sum(axis=1)

    def motor_power(self) -> Array:
        """F_N V_N: the power the motor that moves the end puts in, W."""
        v_end = self.experiment.muscle.length * self.stretch_velocity
        return self.muscle_force * v_end

    def internal_power(self) -> Array:
        """sum_i F_i dl_i/dt: the power the segments take up, W."""
        ls = self.experiment.segment_length
        rate = self.strain_rate * self.experiment.muscle.eps0 * ls
        return (self.force * rate).sum(axis=1)

    def momentum(self) -> Array:
        return self.experiment.node_mass * self.velocity.sum(axis=1)


def _frame_times(protocol: Protocol, frames: int) -> Array:
    return np.linspace(0.0, protocol.t_end, frames)


def run(
    exp: Experiment,
    *,
    method: str = "cvode",
    rtol: float = 1e-4,
    atol: float | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    wall_time: float | None = None,
    cancel: Cancel | None = None,
    watch: Watch | None = None,
) -> ExperimentResult:
    """Integrate ``exp`` over its protocol, piece by piece (module docstring).

    Options as :func:`muscle_core.results.simulate` (which calls this for an
    Experiment); the budget (max_steps, wall_time, cancel) is for the whole run. Nothing
    the solver does raises: the result has ``success``, ``status``, the message, and the
    frames it reached. ``watch`` (runcontrol.Watch), if given, replaces the three.
    """
    start = time.perf_counter()
    watch = Watch(max_steps, wall_time, cancel) if watch is None else watch
    ode = ExperimentODE(exp)
    proto = exp.protocol
    n = exp.segments
    frames_t = _frame_times(proto, exp.frames)
    y = np.zeros(ode.size)
    y[0::2] = exp.initial_displacement()
    if atol is None:
        # the isometric chain's rule (chain.default_atol), at least at its a = 0.01: a
        # protocol drives deviations of its own, and a = 0 must not mean atol = 0
        tol: float | Array = np.empty(ode.size)
        tol[0::2], tol[1::2] = atol_for(max(exp.perturbation, 0.01), rtol)  # type: ignore[index]
    else:
        tol = float(atol)
    out_t, out_y, out_v, out_a, out_att = [], [], [], [], []
    attached: Array | None = None
    a_before = 0.0  # a(0-): unbound before the run
    v_before = 0.0  # the muscle is at rest before t = 0
    node = np.arange(1, n, dtype=float)
    status, msg, name = Status.REACHED_END, "reached t_end", method
    steps = rhs = jac = 0
    for t0, t1 in proto.segments():
        lam0, v = proto.stretch.piece(t0, t1)
        if v != v_before and exp.velocity_jump == "inertial":  # nodes keep their velocity
            y[1::2] -= node * ((v - v_before) / exp.muscle.eps0)
        a0, da = proto.activation.piece(t0, t1)
        if a_before <= 0.0 and exp.titin_stiffness:  # binding as activation rises from 0
            ode.set_piece(t0, lam0, v, a0, da, None)
            attached = ode.stretch_rate(t0, y)[0].copy()
        ode.set_piece(t0, lam0, v, a0, da, attached)
        # frames within round-off of a breakpoint are taken at the breakpoint (CVODE
        # refuses an output time too close to its start)
        eps = 1e-9 * max(1.0, t1)
        inside = frames_t[(frames_t > t0 + eps) & (frames_t < t1 - eps)]
        t_eval = np.concatenate(([t0], inside, [t1]))
        # which of t_eval are frames: t0 only for the first piece, t1 if it is one
        is_frame = np.ones(t_eval.size, dtype=bool)
        is_frame[0] = t0 == 0.0
        is_frame[-1] = bool(np.any(np.abs(frames_t - t1) <= eps))
        try:
            piece = integrate(ode, t_eval, y, method=method, rtol=rtol, atol=tol, watch=watch)
        except (RuntimeError, FloatingPointError) as exc:
            piece = Integration(
                t_eval[:1], y[None, :], Status.FAILED, f"solver failed: {exc}", method, 0, 0, 0
            )
        name = piece.method
        steps = watch.steps  # one Watch over every piece: its count is the run's
        rhs += piece.rhs_evaluations
        jac += piece.jacobian_evaluations
        reached = min(piece.t.size, t_eval.size)
        keep = np.flatnonzero(is_frame[:reached])
        for j in keep:
            tt, yy = float(t_eval[j]), piece.y[j]
            out_t.append(tt)
            out_y.append(yy)
            out_v.append(v)
            out_a.append(ode.activation(tt))
            out_att.append(attached if attached is not None else np.full(n, np.nan))
        if piece.status != Status.REACHED_END or piece.t.size < t_eval.size:
            status = piece.status if piece.status != Status.REACHED_END else Status.FAILED
            msg = f"at t = {piece.t[-1]:.4g} s: {piece.message}"
            break
        y = piece.y[-1].copy()
        v_before = v
        a_before = a0 + da * (t1 - t0)
    wall = time.perf_counter() - start
    t = np.asarray(out_t)
    ys = np.asarray(out_y).reshape(t.size, ode.size)
    vel = np.asarray(out_v)
    lam_m = proto.stretch(t)
    zero = np.zeros((t.size, 1))
    x, w = ys[:, 0::2], ys[:, 1::2]
    stretch = np.diff(np.hstack([zero, x, zero]), axis=1) + lam_m[:, None]
    rate = np.diff(np.hstack([zero, w, zero]), axis=1) + (vel / exp.muscle.eps0)[:, None]
    idx = np.arange(1, n)
    ls = exp.segment_length
    node_v = ls * (exp.muscle.eps0 * w + idx[None, :] * vel[:, None])
    return ExperimentResult(
        t,
        stretch,
        rate,
        lam_m,
        vel,
        np.asarray(out_a),
        np.asarray(out_att).reshape(t.size, n),
        node_v,
        status == Status.REACHED_END,
        Status(status),
        msg,
        name,
        steps,
        rhs,
        jac,
        wall,
        exp,
    )
