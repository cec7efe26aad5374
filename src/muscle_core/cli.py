"""Command line: ``muscle-core {curve,spectrum,simulate,reproduce} [options] [--json]``.

Every sub-command takes the model options, checks them against the ranges declared on
:class:`Muscle` and :class:`Chain`, and with ``--json`` prints exactly one JSON object on
stdout. Bad input prints one line on stderr naming the option and its range, exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

import numpy as np

from . import __version__
from .chain import Chain, simulate
from .integrate import METHODS
from .muscle import Muscle
from .validation import allowed, coerce

__all__ = ["build_chain", "main"]

#: option -> (owner class, parameter name)
MODEL_OPTIONS: dict[str, tuple[type, str]] = {
    "--lambda-m": (Chain, "lambda_m"),
    "--segments": (Chain, "segments"),
    "--chi-bm": (Muscle, "chi_bm"),
    "--kappa-ratio": (Muscle, "kappa_ratio"),
    "--nu": (Muscle, "nu"),
    "--activation": (Muscle, "activation"),
    "--curves": (Muscle, "curves"),
    "--lame": (Muscle, "lame"),
    "--perturbation": (Chain, "perturbation"),
    "--seed": (Chain, "seed"),
    "--t-end": (Chain, "t_end"),
    "--frames": (Chain, "frames"),
    "--model": (Chain, "model"),
    "--f0": (Muscle, "f0"),
    "--length": (Muscle, "length"),
    "--eps0": (Muscle, "eps0"),
    "--sigma0": (Muscle, "sigma0"),
    "--density": (Muscle, "density"),
}

UNITS = {"t_end": "s", "f0": "N", "length": "m", "eps0": "1/s", "sigma0": "Pa", "density": "kg/m^3"}


class _Parser(argparse.ArgumentParser):
    """argparse, but its errors are one line and exit 2 (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"muscle-core: error: {message}\n")


def _add_model_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("model")
    for opt, (owner, name) in MODEL_OPTIONS.items():
        par = owner.param[name]
        unit = f" ({UNITS[name]})" if name in UNITS else ""
        g.add_argument(
            opt,
            dest=name,
            metavar=opt.strip("-").upper().replace("-", "_"),
            default=None,
            help=f"{par.doc.rstrip('.')}{unit}; {allowed(par)}; default {par.default}",
        )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def build_chain(args: argparse.Namespace) -> Chain:
    """A checked Chain from parsed options; ValueError names the option and its range."""
    values: dict[type, dict[str, Any]] = {Muscle: {}, Chain: {}}
    for opt, (owner, name) in MODEL_OPTIONS.items():
        raw = getattr(args, name, None)
        if raw is not None:
            values[owner][name] = coerce(owner, name, raw, label=opt)
    return Chain(Muscle(**values[Muscle]), **values[Chain])


def _fin(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def cmd_curve(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    mu = chain.muscle
    sc = mu.static_curve()
    crit = mu.critical_chi()
    dip = mu.dip()
    return {
        "curves": mu.curves,
        "stretch": sc.stretch.tolist(),
        "active": sc.active.tolist(),
        "passive": sc.passive.tolist(),
        "base": sc.base.tolist(),
        "total": sc.total.tolist(),
        "dip": list(dip) if dip else None,
        "dips": [list(d) for d in mu.dips()],
        "chi_critical": crit.chi,
        "chi_critical_stretch": crit.stretch,
        "unremovable_dip": [list(d) for d in crit.unremovable],
        "slope_at_lambda_m": float(mu.stiffness(chain.lambda_m)) / mu.f0,
    }


def cmd_spectrum(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    from .stability import damped_spectrum, report, undamped_spectrum

    und, dam, rep = undamped_spectrum(chain), damped_spectrum(chain), report(chain)
    return {
        "undamped": [[float(z.real), float(z.imag)] for z in und],
        "damped": [[float(z.real), float(z.imag)] for z in dam],
        "max_real_undamped": float(und.real.max()),
        "max_real_damped": float(dam.real.max()),
        "stable": rep.stable,
        "slope_at_lambda_m": rep.slope,
        "re_msk": chain.muscle.re_msk,
    }


def cmd_simulate(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    from .stability import measured_growth_rate, report, verdict

    res = simulate(chain, method=args.method, **({"rtol": args.rtol} if args.rtol else {}))
    rep = report(chain)
    v = verdict(res)
    return {
        "time": res.t.tolist(),
        "stretch": res.stretch.tolist(),
        "stretch_final": res.stretch_final.tolist(),
        "growth_rate_predicted": rep.growth_rate_predicted,
        "growth_rate_measured": _fin(measured_growth_rate(res)),
        "stable": v.stable,
        "split": v.split,
        "time_to_split": v.time_to_split,
        "re_msk": chain.muscle.re_msk,
        "solver": res.solver_info(),
    }


def cmd_reproduce(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    from .reproduce import reproduce

    return reproduce(args.out, progress=not args.json)


def _summary(name: str, out: dict[str, Any]) -> str:
    """A few human lines instead of the full arrays."""
    skip = {"stretch", "active", "passive", "base", "total", "time", "undamped", "damped"}
    lines = []
    for k, v in out.items():
        if k in skip:
            continue
        if isinstance(v, list) and len(v) > 8:
            v = f"[{len(v)} values]"
        lines.append(f"{k}: {v}")
    return "\n".join(lines)


COMMANDS: dict[str, tuple[Callable[[argparse.Namespace, Chain], dict[str, Any]], str]] = {
    "curve": (cmd_curve, "static force-length curve, its dip and the critical chi_BM"),
    "spectrum": (cmd_spectrum, "undamped (paper) and damped eigenvalue spectra"),
    "simulate": (cmd_simulate, "integrate the chain and compare growth rates"),
    "reproduce": (cmd_reproduce, "write every figure of the paper and summary.json"),
}


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="muscle-core", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"muscle-core {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (_, help_) in COMMANDS.items():
        s = sub.add_parser(name, help=help_, description=help_)
        _add_model_options(s)
        if name == "simulate":
            s.add_argument("--method", choices=METHODS, default="cvode", help="integrator")
            s.add_argument("--rtol", type=float, default=None, help="relative tolerance")
        if name == "reproduce":
            s.add_argument("--out", required=True, help="output directory")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        chain = build_chain(args)
        if getattr(args, "rtol", None) is not None and not (0 < args.rtol < 1):
            raise ValueError(f"--rtol must be a number in (0, 1); got {args.rtol:g}")
    except ValueError as exc:
        print(f"muscle-core: error: {exc}", file=sys.stderr)
        return 2
    fn = COMMANDS[args.command][0]
    try:
        out = fn(args, chain)
    except ValueError as exc:  # bad combinations found while computing
        print(f"muscle-core: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        json.dump(out, sys.stdout, allow_nan=False, default=_fin)
        sys.stdout.write("\n")
    else:
        print(_summary(args.command, out))
    solver = out.get("solver")
    return 1 if isinstance(solver, dict) and not solver.get("success", True) else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
