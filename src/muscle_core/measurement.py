"""Growth rates read from a run: a fit to the linear window of the spread.

Linear theory (:mod:`muscle_core.stability`) describes the chain only while the
perturbation is small, and a solver resolves it only while the perturbation stays well
above its absolute tolerance. A measured growth rate must therefore come from the frames
where both hold:

* **linear**: the segment forces are their linearisation about (lambda_M, 0) to within
  LINEAR_TOL. Per frame, with d_i = l_i - lambda_M and strain rates e_i, the stiffness
  part S_i = F(l_i, 0) - F(lambda_M, 0) and the damping part D_i = F(l_i, e_i) - F(l_i, 0)
  are projected on their linear forms K d_i and c_i e_i (c_i the one-sided damping of
  segment i's side, :func:`muscle_core.stability.linear_coefficients`):

      nonlinearity = |sum d S / (K sum d^2) - 1| + |sum e D / sum c e^2 - 1|,

  the relative change of the effective stiffness and damping that set the rate -K/c.
  The start (e = 0) borrows the next frame's value: its damping is not yet seen.
* **resolved**: the spread is at least FLOOR_FACTOR times ``spread_floor``, the
  absolute tolerance in stretch (within it, the spread is wrong by up to 1 %, measured).

The fit is a least-squares line through log(spread) over the longest run of at least
MIN_FRAMES consecutive frames that are both. If there is none, the fit takes the least
nonlinear frames instead (within 1.5 times the smallest nonlinearity) and says so
(``linear`` False): at a = 0.01 the sfu curve's force-velocity curvature (F_V'' = 372 on
the lengthening side) makes every splitting run about 4 % nonlinear from its start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .kernels import frame_nonlinearity
from .muscle import HillForce
from .results import SimulationResult

__all__ = [
    "FLOOR_FACTOR",
    "LINEAR_TOL",
    "MIN_FRAMES",
    "GrowthFit",
    "growth_fit",
    "nonlinearity",
]

Array = NDArray[np.float64]

#: largest nonlinearity (relative change of effective stiffness plus damping) of a frame
#: in the linear window
LINEAR_TOL = 0.01
#: the window's spread stays above this many times the run's spread floor
FLOOR_FACTOR = 100.0
#: fewest frames of a window
MIN_FRAMES = 4
#: the fallback window: frames within this factor of the least nonlinear one
_FALLBACK_FACTOR = 1.5
#: points (frames x segments) of the coarse pass that screens a large run's frames
COARSE_POINTS = 40_000


@dataclass(frozen=True)
class GrowthFit:
    """A growth rate fitted to log(spread) over one window of frames.

    rate : the slope, 1/s (NaN if no window has MIN_FRAMES frames).
    t_start, t_stop : the window, s. spread_start, spread_stop : the spread there.
    frames : frames in the window.
    linear : every frame of the window is linear to LINEAR_TOL and resolved (spread >=
        FLOOR_FACTOR x floor); False for the fallback window, whose rate is that of a
        nonlinear run and not a test of linear theory.
    nonlinearity : the largest nonlinearity in the window (see the module).
    floor : the spread floor of the run (its absolute tolerance in stretch).
    reason : the window, or why there is none, in words.
    """

    rate: float
    t_start: float
    t_stop: float
    spread_start: float
    spread_stop: float
    frames: int
    linear: bool
    nonlinearity: float
    floor: float
    reason: str

    def as_dict(self) -> dict[str, object]:
        """For JSON: the window, its spreads, whether it is linear, and why."""
        return {
            "t": [self.t_start, self.t_stop],
            "spread": [self.spread_start, self.spread_stop],
            "frames": self.frames,
            "linear": self.linear,
            "nonlinearity": self.nonlinearity,
            "floor": self.floor,
            "reason": self.reason,
        }


def nonlinearity(
    result: SimulationResult, frames: NDArray[np.intp] | None = None, *, chunk: int = 20_000
) -> Array:
    """Per frame, how far the forces are from their linearisation (see the module), >= 0.

    ``frames``: the frame indices to evaluate (default all); the others are NaN. inf
    where the linear stiffness K is zero (no linear rate to compare with), NaN where the
    strain rates are unknown (an overdamped frame the balance cannot hold). ``chunk``
    bounds the points evaluated at once (cache-sized: 2.5x faster than all at once).
    """
    chain = result.chain
    hill = HillForce(chain.muscle)
    lam_m = np.array([chain.lambda_m])
    f0, k0, _ = hill.with_slopes(lam_m, np.zeros(1))
    _, amp = hill.split(lam_m)
    short, long = hill.velocity.slopes_at_zero()
    c_short, c_long = float(amp[0]) * short, float(amp[0]) * long
    fv0 = float(hill.velocity.value(0.0))
    n_frames, n = result.stretch.shape
    want = np.arange(n_frames) if frames is None else np.unique(frames)
    # the start has no strain rates yet (its damping is not measured): it borrows frame 1
    todo = np.union1d(want, [1]) if n_frames > 1 and want.size and want[0] == 0 else want
    out = np.full(n_frames, np.nan)
    compiled = frame_nonlinearity(chain.muscle)
    if compiled is not None:  # the same formulas, one pass per frame (kernels)
        stretch = np.ascontiguousarray(result.stretch, dtype=float)
        rate = np.ascontiguousarray(result.strain_rate, dtype=float)
        compiled(stretch, rate, todo.astype(np.intp), out, float(lam_m[0]), float(k0[0]),
                 c_short, c_long)  # fmt: skip
        todo = todo[:0]
    step = max(1, chunk // max(n, 1))
    for a in range(0, todo.size, step):
        idx = todo[a : a + step]
        lam, e = result.stretch[idx], result.strain_rate[idx]
        h, amp_l = hill.split(lam.ravel())
        static = (h + amp_l * fv0).reshape(lam.shape)  # F(l, 0) / F0
        damp = (amp_l * (hill.velocity.value(e.ravel()) - fv0)).reshape(lam.shape)
        d = lam - lam_m[0]
        c = np.where(e > 0.0, c_long, c_short)
        with np.errstate(divide="ignore", invalid="ignore"):
            dk = np.einsum("ij,ij->i", d, static - f0[0]) / (k0[0] * np.einsum("ij,ij->i", d, d))
            ce = np.einsum("ij,ij->i", c * e, e)
            dc = np.where(ce != 0.0, np.einsum("ij,ij->i", e, damp) / ce, 1.0)
        nl = np.abs(dk - 1.0) + np.abs(dc - 1.0)
        nl[~np.isfinite(nl) & np.isfinite(e).all(axis=1)] = np.inf
        out[idx] = nl
    if n_frames > 1 and want.size and want[0] == 0:
        out[0] = max(out[0], out[1]) if np.isfinite(out[1]) else out[1]
        if 1 not in want:
            out[1] = np.nan
    return out


def _screened_nonlinearity(result: SimulationResult, frames: NDArray[np.intp]) -> Array:
    """nonlinearity() exactly where a window can be, inf where it cannot.

    Only ``frames`` (the resolved ones) can be in a window, so only they are evaluated:
    a stable run's spread often falls to its floor within a few dozen of 201 frames.
    If they still hold many points (a long run of a large chain), a coarse pass over
    every k-th of them (about COARSE_POINTS points) finds those near which the
    nonlinearity is small (within twice LINEAR_TOL, or twice the smallest seen; it
    changes smoothly in time), and only their neighbourhoods are evaluated in full.
    """
    n = result.stretch.shape[1]
    out = np.full(result.stretch.shape[0], np.inf)
    if not frames.size:
        return out
    k = max(1, math.ceil(frames.size * n / COARSE_POINTS))
    if k == 1:
        out[frames] = nonlinearity(result, frames)[frames]
        return out
    at = np.union1d(np.arange(0, frames.size, k), [frames.size - 1])  # positions in frames
    coarse = frames[at]
    rough = nonlinearity(result, coarse)[coarse]
    finite = rough[np.isfinite(rough)]
    limit = max(2.0 * LINEAR_TOL, 2.0 * finite.min()) if finite.size else np.inf
    near = at[~(rough > limit)]  # NaN (unknown) frames stay candidates
    out[coarse] = rough  # exact values; those above the limit cannot be in a window
    if near.size:
        spans = [np.arange(max(0, c - k), min(frames.size, c + k + 1)) for c in near]
        fine = np.setdiff1d(frames[np.unique(np.concatenate(spans))], coarse)
        if fine.size:
            out[fine] = nonlinearity(result, fine)[fine]
    return out


def _blocks(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) of every run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _longest(mask: NDArray[np.bool_]) -> tuple[int, int] | None:
    runs = [r for r in _blocks(mask) if r[1] - r[0] >= MIN_FRAMES]
    return max(runs, key=lambda r: r[1] - r[0]) if runs else None


def growth_fit(result: SimulationResult) -> GrowthFit:
    """The growth rate of ``result``'s spread over its linear, resolved window (module)."""
    s, t = result.spread, result.t
    lam_m = result.chain.lambda_m
    # the stretches hold lambda_M + d: deviations below a few ulp of lambda_M are noise
    floor = max(float(np.nan_to_num(result.spread_floor, nan=0.0)), 8 * np.spacing(lam_m))
    with np.errstate(invalid="ignore"):
        resolved = np.isfinite(s) & (s >= FLOOR_FACTOR * floor)
    nl = _screened_nonlinearity(result, np.flatnonzero(resolved))
    with np.errstate(invalid="ignore"):
        window = _longest(resolved & (nl <= LINEAR_TOL))
    linear = window is not None
    if window is None:
        cand = nl[resolved & np.isfinite(nl)]
        if cand.size:
            with np.errstate(invalid="ignore"):
                window = _longest(resolved & (nl <= _FALLBACK_FACTOR * cand.min()))
    if window is None:
        why = (
            f"no {MIN_FRAMES} consecutive frames with the spread above {FLOOR_FACTOR:g} x "
            f"its floor {floor:.2g}: the run leaves that range too quickly for its frames"
        )
        nan = math.nan
        return GrowthFit(nan, nan, nan, nan, nan, 0, False, nan, floor, why)
    a, b = window
    rate = float(np.polyfit(t[a:b], np.log(s[a:b]), 1)[0])
    worst = float(np.max(nl[a:b]))
    span = f"t = {t[a]:.3g}-{t[b - 1]:.3g} s ({b - a} frames)"
    if linear:
        why = f"linear window {span}: forces within {100 * worst:.2g} % of their linearisation"
    else:
        why = (
            f"no linear window (forces within {LINEAR_TOL:.0%} of their linearisation, spread "
            f"above {FLOOR_FACTOR:g} x floor); least nonlinear frames {span}, forces "
            f"{100 * worst:.2g} % from linear: a smaller perturbation has a linear phase"
        )
    return GrowthFit(
        rate, float(t[a]), float(t[b - 1]), float(s[a]), float(s[b - 1]), b - a, linear,
        worst, floor, why,
    )  # fmt: skip
