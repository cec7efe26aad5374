"""Command-line parts of the protocol runs (cli.py calls these).

``muscle-core simulate --protocol FILE|NAME`` runs a protocol (protocols.py for the file
format and names) on the chain of the model options, with ``--strength-cov``,
``--length-cov``, ``--distribution`` and ``--heterogeneity-seed`` for a seeded
heterogeneous draw, ``--titin`` for the stabiliser's k_T and ``--damping`` for the
parallel damper. ``muscle-core campbell2011 --out DIR`` and ``heidlauf2017 --out DIR``
rerun the two papers (literature.py).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from .chain import Chain
from .experiment import STARTS, VELOCITY_JUMPS, Experiment, run
from .heterogeneity import DISTRIBUTIONS, MAX_COV, Heterogeneity, draw
from .measures import force_enhancement, summary
from .protocols import BUILTINS, load_protocol
from .results import check_method, check_rtol
from .segments import DEFAULT_DAMPING
from .titin import MAX_TITIN_STIFFNESS

__all__ = [
    "add_protocol_options",
    "cmd_campbell2011",
    "cmd_heidlauf2017",
    "cmd_protocol",
    "wants_protocol",
]

_OPTIONS = (
    "protocol",
    "strength_cov",
    "length_cov",
    "titin",
    "damping",
    "heterogeneity_seed",
    "distribution",
    "velocity_jump",
    "start",
)


def add_protocol_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("protocols, heterogeneity, titin (docs/protocols.md)")
    g.add_argument(
        "--protocol",
        default=None,
        metavar="FILE|NAME",
        help=f"a protocol .json/.csv file or one of {', '.join(BUILTINS)}",
    )
    g.add_argument(
        "--strength-cov", default=None, help=f"CoV of segment strengths F0_i/F0; [0, {MAX_COV:g}]"
    )
    g.add_argument(
        "--length-cov", default=None, help=f"CoV of segment optimal lengths; [0, {MAX_COV:g}]"
    )
    g.add_argument(
        "--distribution", default=None, choices=DISTRIBUTIONS, help="of the draw; default normal"
    )
    g.add_argument("--heterogeneity-seed", default=None, help="seed of the draw; default 0")
    g.add_argument(
        "--titin",
        default=None,
        help=f"titin stiffness k_T, F0 per unit stretch; [0, {MAX_TITIN_STIFFNESS:g}]",
    )
    g.add_argument(
        "--damping",
        default=None,
        help=f"parallel damping beta (F0); [0, 10]; default {DEFAULT_DAMPING}",
    )
    g.add_argument(
        "--velocity-jump",
        default=None,
        choices=VELOCITY_JUMPS,
        help="where the end's velocity jumps: inertial (the nodes keep theirs; default) or "
        "affine (the massless-chain response)",
    )
    g.add_argument(
        "--start",
        default=None,
        choices=STARTS,
        help="where the segments start: rest (the relaxed chain's passive balance; default) "
        "or uniform (all at lambda_M(0), not at rest if optimal lengths differ)",
    )


def wants_protocol(args: argparse.Namespace) -> bool:
    return any(getattr(args, k, None) is not None for k in _OPTIONS)


def _number(raw: str | None, label: str, lo: float, hi: float, default: float) -> float:
    if raw is None:
        return default
    try:
        v = float(raw)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{label} must be a number in [{lo:g}, {hi:g}]; got {raw!r}")
    return v


def build_experiment(args: argparse.Namespace, chain: Chain) -> Experiment:
    """The Experiment of the options; ValueError names a bad option."""
    for opt, name in (("--lambda-m", "lambda_m"), ("--t-end", "t_end")):
        if args.protocol is not None and getattr(args, name, None) is not None:
            raise ValueError(
                f"{opt} has no effect with --protocol, which sets lambda_M(t) and t_end"
            )
    if chain.model != "inertial":
        raise ValueError("--model overdamped is not available with protocols; use inertial")
    if args.protocol is not None:
        proto = load_protocol(args.protocol)
    else:
        from .protocols import isometric

        proto = isometric(chain.lambda_m, t_end=chain.t_end)
    n = chain.segments
    s_cov = _number(args.strength_cov, "--strength-cov", 0.0, MAX_COV, 0.0)
    l_cov = _number(args.length_cov, "--length-cov", 0.0, MAX_COV, 0.0)
    h_seed = _number(args.heterogeneity_seed, "--heterogeneity-seed", 0, 2**32 - 1, 0.0)
    if h_seed != int(h_seed):
        raise ValueError(
            f"--heterogeneity-seed must be a whole number; got {args.heterogeneity_seed!r}"
        )
    het = (
        draw(
            n,
            strength_cov=s_cov,
            length_cov=l_cov,
            seed=int(h_seed),
            distribution=args.distribution or "normal",
        )
        if s_cov or l_cov
        else Heterogeneity.uniform(n)
    )
    return Experiment(
        proto,
        chain.muscle,
        n,
        het,
        _number(args.titin, "--titin", 0.0, MAX_TITIN_STIFFNESS, 0.0),
        _number(args.damping, "--damping", 0.0, 10.0, DEFAULT_DAMPING),
        # 0 is allowed here (an unperturbed protocol, e.g. Campbell's uniform chain)
        _number(args.perturbation, "--perturbation", 0.0, 0.1, chain.perturbation),
        chain.seed,
        chain.frames,
        args.velocity_jump or "inertial",
        args.start or "rest",
    )


def cmd_protocol(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    """simulate --protocol: the frames, the force trace, CoV and every measure."""
    exp = build_experiment(args, chain)
    kw: dict[str, Any] = {"method": check_method("inertial", args.method, label="--method")}
    if args.rtol is not None:
        check_rtol(args.rtol, label="--rtol")
        kw["rtol"] = args.rtol
    res = run(exp, **kw)
    fe = None
    if res.success and exp.protocol.stretched_then_held() is not None:
        fe = force_enhancement(exp, res, **kw)
    out = summary(res, fe)
    out.update(
        time=res.t.tolist(),
        lambda_m=res.lambda_m.tolist(),
        activation=res.activation.tolist(),
        muscle_force=res.muscle_force.tolist(),
        cov_percent=res.cov.tolist(),
        stretch=res.stretch.tolist(),
        stretch_final=res.stretch[-1].tolist() if res.t.size else [],
    )
    return out


def cmd_campbell2011(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    from .literature import campbell2011

    return campbell2011(args.out)


def cmd_heidlauf2017(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    from .literature import heidlauf2017

    return heidlauf2017(args.out)
