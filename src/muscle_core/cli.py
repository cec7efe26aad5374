"""Command line: ``muscle-core {curve,spectrum,simulate,reproduce,sweep,campbell2011,...}``.

The sub-commands: curve, spectrum, simulate, reproduce, sweep, campbell2011, heidlauf2017.

Every sub-command takes the model options, checks them against the ranges declared on
:class:`Muscle` and :class:`Chain`, and with ``--json`` prints exactly one JSON object on
stdout. Bad input prints one line on stderr naming the option and its range, exit 2.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, redirect_stdout
from typing import Any, NoReturn

import numpy as np
import param

from . import __version__
from .chain import MAX_SEGMENTS, Chain, chain_gain
from .jsonout import dump, finite
from .muscle import Muscle
from .paper import MAP_GRID
from .protocol_cli import (
    add_protocol_options,
    cmd_campbell2011,
    cmd_heidlauf2017,
    cmd_protocol,
    wants_protocol,
)
from .results import MODEL_METHODS, check_memory, check_method, check_rtol, simulate
from .validation import MODEL_PARAMETERS, allowed, coerce

__all__ = ["build_chain", "main"]

#: option -> (owner class, parameter name): --lambda-m sets Chain.lambda_m, and so on
MODEL_OPTIONS: dict[str, tuple[type[param.Parameterized], str]] = {
    "--" + name.replace("_", "-"): (owner, name) for name, owner in MODEL_PARAMETERS.items()
}

#: every integrator of either model, for --method
ALL_METHODS = tuple(dict.fromkeys(m for ms in MODEL_METHODS.values() for m in ms))

#: memory of one stored stretch in the output: a Python float in a list and its JSON text
JSON_BYTES_PER_VALUE = 60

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
            help=f"{(par.doc or name).rstrip('.')}{unit}; {allowed(par)}; default {par.default}",
        )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def build_chain(args: argparse.Namespace) -> Chain:
    """A checked Chain from parsed options; ValueError names the option and its range."""
    values: dict[type, dict[str, Any]] = {Muscle: {}, Chain: {}}
    for opt, (owner, name) in MODEL_OPTIONS.items():
        raw = getattr(args, name, None)
        if name == "perturbation" and getattr(args, "protocol", None):
            continue  # a protocol run takes [0, 0.1] (protocol_cli); a chain (0, 0.1]
        if raw is not None:
            values[owner][name] = coerce(owner, name, raw, label=opt)
    chain = Chain(Muscle(**values[Muscle]), **values[Chain])
    try:
        chain_gain(chain.muscle, chain.segments)
    except ValueError as exc:
        names = "f0, length, density, sigma0 and eps0"
        raise ValueError(
            str(exc).replace(names, "--f0, --length, --density, --sigma0 and --eps0")
        ) from None
    return chain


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
    from .stability import KINKED_NOTE, damped_spectrum, report, undamped_spectrum

    und, dam, rep = undamped_spectrum(chain), damped_spectrum(chain), report(chain)
    out = {
        "undamped": np.column_stack([und.real, und.imag]).tolist(),
        "damped": np.column_stack([dam.real, dam.imag]).tolist(),
        "max_real_undamped": float(und.real.max()),
        "max_real_damped": float(dam.real.max()),
        "growth_rate": rep.growth_rate_predicted,
        "growth_rate_bounds": list(rep.growth_rate_bounds),
        "oscillatory": rep.oscillatory,
        "stable": rep.stable,
        "slope_at_lambda_m": rep.slope,
        "re_msk": chain.muscle.re_msk,
    }
    if rep.growth_rate_bounds[0] != rep.growth_rate_bounds[1]:
        lengthening = damped_spectrum(chain, side="lengthening")
        out["damped_lengthening"] = np.column_stack([lengthening.real, lengthening.imag]).tolist()
        out["note"] = KINKED_NOTE
    return out


def cmd_simulate(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    from .measurement import growth_fit
    from .stability import predicted_window_rate, report, verdict

    if wants_protocol(args):  # protocols, heterogeneity, titin: protocol_cli.py
        return cmd_protocol(args, chain)

    res = simulate(chain, method=args.method, rtol=args.rtol)
    rep = report(chain)
    v = verdict(res)
    fit = growth_fit(res)
    return {
        "time": res.t.tolist(),
        "stretch": res.stretch.tolist(),
        "stretch_final": res.stretch_final.tolist(),
        "growth_rate_predicted": rep.growth_rate_predicted,
        "growth_rate_bounds": list(rep.growth_rate_bounds),
        "growth_rate_measured": finite(fit.rate),
        "growth_rate_window": fit.as_dict(),
        "growth_rate_predicted_window": finite(predicted_window_rate(res, fit)),
        "stable": v.stable,
        "state": v.state,
        "stable_predicted": rep.stable,
        "split": v.split,
        "time_to_split": v.time_to_split,
        "spread_final": float(res.spread[-1]),
        "spread_floor": res.spread_floor,
        "re_msk": chain.muscle.re_msk,
        "solver": res.solver_info(),
    }


def cmd_reproduce(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    from .reproduce import reproduce

    return reproduce(args.out, progress=not args.json)


#: the stability map of the dashboard: the paper's lambda_M range, chi_BM up to 2 x 0.0015
DEFAULT_GRID = MAP_GRID


def cmd_sweep(args: argparse.Namespace, chain: Chain) -> dict[str, Any]:
    """A stability map over ``--grid`` axes: linear, plus simulation ensembles with
    ``--nonlinear``, locally or on the Dask cluster at ``--scheduler``."""
    import time

    from . import sweep

    axes: dict[str, Any] = {}
    for spec in args.grid or DEFAULT_GRID:
        key, values = sweep.parse_grid(spec, label="--grid")
        if key in axes:
            raise ValueError(f"--grid {key} is given twice")
        axes[key] = values
    for key in axes:  # a swept parameter cannot also be fixed
        opt = "--" + key.replace("_", "-")
        if getattr(args, key, None) is not None:
            if not args.grid:
                raise ValueError(
                    f"{opt} is swept by the default grid ({' '.join(DEFAULT_GRID)}); "
                    "give --grid axes that leave it fixed"
                )
            raise ValueError(f"{opt} and --grid {key} both set it; give one of them")
    if args.seed is not None:
        raise ValueError("--seed has no effect on sweep; give the seeds with --seeds")
    out_path = sweep.check_output_path(args.out, label="--out") if args.out else None
    if args.scheduler and not args.nonlinear:
        raise ValueError(
            "--scheduler applies to --nonlinear ensembles; the linear map runs locally"
        )
    for opt in ("method", "rtol", "workers"):
        if getattr(args, opt) is not None and not args.nonlinear:
            raise ValueError(f"--{opt} applies to --nonlinear ensembles; the linear map has none")
    workers = None
    if args.workers is not None:
        workers = _whole(args.workers, "--workers", 1, 1024)
    seeds = sweep.parse_seeds(args.seeds, label="--seeds")
    start = time.perf_counter()
    with _stop_on_signals() as received:  # SIGTERM stops the work as Ctrl-C does
        try:
            if args.nonlinear:
                ds = sweep.ensemble_map(
                    axes,
                    seeds,
                    chain,
                    method=args.method,
                    rtol=args.rtol,
                    scheduler=args.scheduler,
                    workers=workers,
                    progress=not args.no_progress,
                )
            else:
                ds = sweep.linear_map(axes, chain)
        except KeyboardInterrupt:  # before any point was done: nothing to save
            name = signal.Signals(received[-1] if received else signal.SIGINT).name
            print(f"muscle-core: interrupted ({name}) before any result; nothing saved",
                  file=sys.stderr)  # fmt: skip
            return {"interrupted": True, "signal": name, "out": None}
    wall = time.perf_counter() - start
    with _signals_held() as held:  # a signal now would cost the work done: finish first
        if out_path is not None:
            sweep.save(ds, out_path)
    result = sweep.summary(ds)
    result.update(out=str(out_path) if out_path else None, wall_seconds=wall)
    if result.get("interrupted") or held:
        name = signal.Signals(([*received, *held] or [signal.SIGINT])[-1]).name
        result.update(interrupted=True, signal=name)
        where = f"; results so far in {out_path}" if out_path else ""
        done = (
            f"{result['simulations_done']} of {result['simulations']} simulations done"
            if "simulations" in result
            else "the linear map is complete"
        )
        print(f"muscle-core: interrupted ({name}): {done}{where}", file=sys.stderr)
    return result


@contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Python's and C's stdout both go to stderr meanwhile.

    ``redirect_stdout`` catches Python's prints only; SUNDIALS' logger writes its
    warnings ("t + h = t on the next step") with C's printf to file descriptor 1, so
    that descriptor is pointed at stderr too, and C's buffers are flushed before it is
    given back.
    """
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no file descriptor 1 (a closed stdout): nothing C could write to
        with redirect_stdout(sys.stderr):
            yield
        return
    libc = ctypes.CDLL(None)
    os.dup2(2, 1)
    try:
        with redirect_stdout(sys.stderr):
            yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


@contextmanager
def _stop_on_signals() -> Iterator[list[int]]:
    """SIGTERM raises KeyboardInterrupt, as SIGINT does; the list records SIGTERMs.

    A batch scheduler's time limit, ``timeout`` and ``docker stop`` send SIGTERM: the
    sweep then stops and saves what it has done instead of losing it.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received  # only the main thread may handle signals
        return

    def stop(signum: int, frame: object) -> None:
        received.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def _signals_held() -> Iterator[list[int]]:
    """SIGINT and SIGTERM are recorded, not acted on, meanwhile (while a file is written)."""
    held: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return

    def hold(signum: int, frame: object) -> None:
        held.append(signum)

    previous = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield held
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _whole(raw: str, label: str, lo: int, hi: int) -> int:
    try:
        value = float(raw)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value == int(value) and lo <= value <= hi):
        raise ValueError(f"{label} must be a whole number in [{lo}, {hi}]; got {raw!r}")
    return int(value)


def _add_sweep_options(s: argparse.ArgumentParser) -> None:
    g = s.add_argument_group("grid and execution")
    g.add_argument(
        "--grid",
        action="append",
        metavar="NAME=SPEC",
        help="an axis: NAME=START:STOP:COUNT or NAME=V1,V2,...; NAME one of lambda_m, "
        "chi_bm, kappa_ratio, segments, activation, curves; repeat for more axes "
        f"(default: {' '.join(DEFAULT_GRID)})",
    )
    g.add_argument(
        "--nonlinear",
        action="store_true",
        help="also simulate every point from several seeds (final spread, split, time)",
    )
    g.add_argument(
        "--seeds",
        default="4",
        help="seeds per point: a count n (seeds 0..n-1) or a list 3,7,11; default 4",
    )
    g.add_argument("--out", default=None, help="write the map to FILE.nc (netCDF) or FILE.csv")
    g.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the ensembles on the Dask cluster at ADDRESS (e.g. tcp://10.0.0.5:8786)",
    )
    g.add_argument(
        "--workers",
        default=None,
        help="local worker processes for ensembles (default: one per CPU, or in process below "
        "128 simulations; 1 = in process)",
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _summary(name: str, out: dict[str, Any]) -> str:
    """A few human lines instead of the full arrays."""
    skip = {"stretch", "active", "passive", "base", "total", "time", "undamped", "damped"}
    skip |= {"lambda_m", "activation", "muscle_force", "cov_percent", "protocol", "runs"}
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
    "sweep": (cmd_sweep, "stability map over a parameter grid, locally or on a Dask cluster"),
    "campbell2011": (
        cmd_campbell2011,
        "rerun Campbell et al. 2011: force enhancement after stretch",
    ),
    "heidlauf2017": (
        cmd_heidlauf2017,
        "rerun Heidlauf et al. 2017: active stretch with and without titin",
    ),
}


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="muscle-core", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"muscle-core {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (_, help_) in COMMANDS.items():
        s = sub.add_parser(name, help=help_, description=help_)
        _add_model_options(s)
        if name in ("simulate", "sweep"):
            s.add_argument(
                "--method",
                choices=ALL_METHODS,
                default=None,
                help="integrator: cvode (default), rodas3 (compiled; the isometric chain with "
                "the sfu curves), auto (rodas3 up to N = 25, else cvode), bdf, radau or lsoda "
                "for the inertial model; auto (default: rk45, or bdf where a stiff base material "
                "makes rk45 slow), rk45 or bdf for --model overdamped",
            )
            s.add_argument(
                "--rtol",
                type=float,
                default=None,
                help="relative tolerance in (0, 1); default 1e-4 (inertial), 1e-6 (overdamped)",
            )
        if name in ("reproduce", "campbell2011", "heidlauf2017"):
            s.add_argument("--out", required=True, help="output directory")
        if name == "simulate":
            add_protocol_options(s)
        if name == "sweep":
            _add_sweep_options(s)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        chain = build_chain(args)
        if args.command == "simulate":
            if chain.segments > MAX_SEGMENTS:
                raise ValueError(
                    f"--segments must be a whole number in [3, {MAX_SEGMENTS}] for simulate; "
                    f"got {chain.segments}"
                )
            check_memory(chain, bytes_per_value=JSON_BYTES_PER_VALUE, label="--frames x --segments")
        if args.command in ("reproduce", "campbell2011", "heidlauf2017"):
            given = [opt for opt, (_, name) in MODEL_OPTIONS.items() if getattr(args, name)]
            if given:
                raise ValueError(
                    f"{given[0]} has no effect on reproduce, which always uses the paper's "
                    "settings; leave the model options out"
                )
        if hasattr(args, "rtol"):
            check_rtol(args.rtol, label="--rtol")
            check_method(chain.model, args.method, label="--method")
    except ValueError as exc:
        print(f"muscle-core: error: {exc}", file=sys.stderr)
        return 2
    fn = COMMANDS[args.command][0]
    try:
        # stdout is for the result alone: whatever a library prints meanwhile goes to stderr
        with _stdout_to_stderr():
            out = fn(args, chain)
    except ValueError as exc:  # bad combinations found while computing
        print(f"muscle-core: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.json:
            dump(out, sys.stdout)
        else:
            print(_summary(args.command, out))
        sys.stdout.flush()
    except BrokenPipeError:  # the reader went away (``| head``): not our error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # as a shell reports death by SIGPIPE
    if out.get("interrupted"):  # sweep: SIGINT (130) or SIGTERM (143), work done kept
        return 128 + int(signal.Signals[out.get("signal", "SIGINT")])
    solver = out.get("solver")
    return 1 if isinstance(solver, dict) and not solver.get("success", True) else 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
