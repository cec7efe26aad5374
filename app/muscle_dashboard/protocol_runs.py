"""What the Protocols tab asks muscle_core for: its settings, requests and outcomes.

Kept apart from the tab's view (:mod:`.protocols_view`) and free of Panel and Bokeh, so
that a run can go to the dashboard's worker processes (:class:`~.jobs.ProcessWork`,
which import this package's runner and this module, never Panel): a protocol request
costs 0.07-0.8 s of CPU at N = 50-100, which on the server's thread pool would hold the
event loop's core (the GIL) while a class waits for its updates.
"""

from __future__ import annotations

import dataclasses
import math
import shlex
import time
from dataclasses import dataclass
from typing import Any

import param

from muscle_core import protocol_figures as pf
from muscle_core.experiment import STARTS, VELOCITY_JUMPS, Experiment, ExperimentResult, run
from muscle_core.figures import PlotData
from muscle_core.figures.protocols import runs_spec
from muscle_core.heterogeneity import MAX_COV, draw
from muscle_core.measures import force_enhancement, summary
from muscle_core.muscle import Muscle
from muscle_core.protocols import BUILTINS, builtin
from muscle_core.runcontrol import Cancel, Status
from muscle_core.titin import MAX_TITIN_STIFFNESS, critical_titin_stiffness

from . import runner
from .runner import MUSCLE_FIELDS

__all__ = [
    "MAX_SEGMENTS",
    "OUTCOMES",
    "RUN_LABELS",
    "SETTINGS",
    "ProtocolOutcome",
    "ProtocolRequest",
    "ProtocolSettings",
    "compute_protocol",
    "titin_map",
]

#: the traces' legend: the run, and the isometric run at its final length (stretch-holds)
RUN_LABELS = ("this run", "isometric at the final λ_M")
#: most segments a dashboard protocol run takes (0.3-0.45 s at N = 100, docs/protocols.md)
MAX_SEGMENTS = 100


class ProtocolSettings(param.Parameterized):
    """What the Protocols tab runs (the muscle is the dashboard's)."""

    protocol = param.Selector(
        default="stretch-hold", objects=list(BUILTINS), doc="Built-in protocol (docs/protocols.md)."
    )
    segments = param.Integer(
        50, bounds=(3, MAX_SEGMENTS), doc="Number of segments N (the dashboard runs N <= 100)."
    )
    strength_cov = param.Number(
        0.05, bounds=(0.0, MAX_COV), doc="CoV of segment strengths F0_i/F0 (seeded normal draw)."
    )
    length_cov = param.Number(
        0.0, bounds=(0.0, MAX_COV), doc="CoV of segment optimal lengths (seeded normal draw)."
    )
    heterogeneity_seed = param.Integer(
        0, bounds=(0, 2**32 - 1), doc="Seed of the heterogeneity draw."
    )
    titin = param.Number(
        0.0,
        bounds=(0.0, MAX_TITIN_STIFFNESS),
        doc="Titin stiffness k_T, F0 per unit stretch (eq. T1; 0: no stabiliser).",
    )
    # the CLI's (and the live tab's) range: simulate --protocol takes the chain's
    perturbation = param.Number(
        0.01,
        bounds=(0.0, 0.1),
        inclusive_bounds=(False, True),
        doc="Initial random displacements u_i(0) = eta_i l_s, eta_i ~ U[-a, a].",
    )
    velocity_jump = param.Selector(
        default="inertial",
        objects=list(VELOCITY_JUMPS),
        doc="Where the end's velocity jumps: the nodes keep theirs (inertial) or move "
        "affinely (the massless chains of Campbell 2011 and Heidlauf 2017).",
    )
    start = param.Selector(
        default="rest",
        objects=list(STARTS),
        doc="Where the segments start: where the relaxed chain is at rest (rest), or all "
        "at lambda_M(0) (uniform: not at rest if their optimal lengths differ).",
    )


SETTINGS = tuple(ProtocolSettings.param.objects("existing").keys() - {"name"})


@dataclass(frozen=True)
class ProtocolRequest:
    """The settings of one protocol request, immutable (the widgets keep moving)."""

    settings: tuple[tuple[str, Any], ...]
    muscle: tuple[tuple[str, Any], ...]

    @classmethod
    def of(cls, settings: ProtocolSettings, muscle: Muscle) -> ProtocolRequest:
        return cls(
            tuple((k, getattr(settings, k)) for k in sorted(SETTINGS)),
            tuple((k, getattr(muscle, k)) for k in MUSCLE_FIELDS),
        )

    def __getitem__(self, name: str) -> Any:
        return dict(self.settings)[name]

    def experiment(self) -> Experiment:
        """The muscle_core Experiment of these settings."""
        n = self["segments"]
        s_cov, l_cov = self["strength_cov"], self["length_cov"]
        het = (
            draw(n, strength_cov=s_cov, length_cov=l_cov, seed=self["heterogeneity_seed"])
            if s_cov or l_cov
            else None
        )
        return Experiment(
            builtin(self["protocol"]),
            Muscle(**dict(self.muscle)),
            n,
            het,
            titin_stiffness=self["titin"],
            perturbation=self["perturbation"],
            velocity_jump=self["velocity_jump"],
            start=self["start"],
        )

    def cli(self) -> str:
        """The command that runs these settings without the server's budget."""
        words = ["muscle-core", "simulate", "--protocol", self["protocol"]]
        words += ["--segments", str(self["segments"])]
        for name, opt in (
            ("strength_cov", "--strength-cov"),
            ("length_cov", "--length-cov"),
            ("heterogeneity_seed", "--heterogeneity-seed"),
            ("titin", "--titin"),
        ):
            if self[name]:
                words += [opt, f"{self[name]:g}"]
        if self["perturbation"] != ProtocolSettings.param.perturbation.default:
            words += ["--perturbation", f"{self['perturbation']:g}"]
        if self["velocity_jump"] != "inertial":
            words += ["--velocity-jump", self["velocity_jump"]]
        if self["start"] != "rest":
            words += ["--start", self["start"]]
        for name, value in self.muscle:
            if value != Muscle.param[name].default:
                words += [
                    "--" + name.replace("_", "-"),
                    f"{value:g}" if isinstance(value, float) else str(value),
                ]
        return shlex.join([*words, "--json"])


@dataclass
class ProtocolOutcome:
    """What one request produced: the runs, their measures and the figures' PlotData."""

    request: ProtocolRequest
    result: ExperimentResult | None = None
    reference: ExperimentResult | None = None
    summary: dict[str, Any] | None = None
    force: PlotData | None = None
    cov: PlotData | None = None
    trajectories: PlotData | None = None
    titin_map: PlotData | None = None
    critical_titin: float = math.nan
    seconds: float = 0.0
    error: str | None = None

    @property
    def stopped(self) -> bool:
        """A run used up the server's budget (the frames it reached are shown)."""
        runs = (self.result, self.reference)
        return any(r is not None and r.status == Status.BUDGET for r in runs)

    @property
    def cancelled(self) -> bool:
        runs = (self.result, self.reference)
        return any(r is not None and r.status == Status.CANCELLED for r in runs)


# Shared by every session of the process, as runner's caches: a protocol outcome at
# N = 100 holds about 1.5 MB of frames (two runs); the titin maps 140 kB each.
OUTCOMES = runner._LRU(8, max_mb=12)
TITIN_MAPS = runner._LRU(8, max_mb=2)


def titin_map(muscle: Muscle, segments: int, marked: float) -> PlotData:
    key = ("titin_map", tuple((k, getattr(muscle, k)) for k in MUSCLE_FIELDS), segments, marked)
    return TITIN_MAPS.get(key, lambda: pf.titin_map_data(muscle, segments=segments, marked=marked))


def _traces(kind: str, runs: dict[str, ExperimentResult]) -> PlotData:
    data = pf.force_trace_data(runs) if kind == "force_trace" else pf.cov_trace_data(runs)
    # one legend for every protocol (a live figure's legend is drawn once)
    return dataclasses.replace(data, spec=runs_spec(kind, RUN_LABELS), extra={"labels": RUN_LABELS})


def compute_protocol(req: ProtocolRequest, cancel: Cancel | None = None) -> ProtocolOutcome:
    """Answer one request (a worker process or thread); errors become ``.error``.

    The run and its isometric reference share the server's budget (wall time, steps);
    ``cancel``, once set, stops them (a superseded request). Cancelled or stopped
    outcomes are not cached.
    """

    def make() -> ProtocolOutcome:
        t0 = time.perf_counter()
        out = ProtocolOutcome(req)
        try:
            exp = req.experiment()
            res = run(
                exp, wall_time=runner.BUDGET.seconds, max_steps=runner.BUDGET.steps, cancel=cancel
            )
            out.result = res
            fe = None
            if res.success and exp.protocol.stretched_then_held() is not None:
                left_s = max(runner.BUDGET.seconds - res.wall_time, 0.05)
                left_steps = max(runner.BUDGET.steps - res.n_steps, 100)
                fe = force_enhancement(
                    exp, res, wall_time=left_s, max_steps=left_steps, cancel=cancel
                )
                out.reference = fe["reference"]
                if not fe["reference_success"]:
                    fe = None  # a truncated reference has no force at t_end
            if out.cancelled:
                return out
            out.summary = summary(res, fe)
            runs = {RUN_LABELS[0]: res}
            if out.reference is not None:
                runs[RUN_LABELS[1]] = out.reference
            out.force = _traces("force_trace", runs)
            out.cov = _traces("cov_trace", runs)
            out.trajectories = pf.protocol_trajectory_data(res)
            final = exp.protocol.lambda_final
            out.titin_map = titin_map(exp.muscle, exp.segments, final)
            out.critical_titin = critical_titin_stiffness(exp.muscle, final)
        except Exception as exc:  # a bad combination must not take the session down
            out.error = f"{type(exc).__name__}: {exc}"
        out.seconds = time.perf_counter() - t0
        return out

    return OUTCOMES.get(req, make, keep=keep)


def keep(out: ProtocolOutcome) -> bool:
    """Whether an outcome may be cached: a complete run, not a stopped or failed one."""
    return not (out.error or out.stopped or out.cancelled)
