"""The status panel: the verdict of one run next to the linear prediction, as HTML.

Beside the headline: linear theory's rate (for a force-velocity curve kinked at
e = 0, such as thelen2003, the converged rate of the piecewise-linear chain and the two
one-sided spectra that bound it, ``StabilityReport.growth_rate_bounds``), the rate
measured from the run with its window and whether the run had a linear phase
(``muscle_core.measurement.growth_fit``), the run's own verdict (``Verdict.state``), and
one line on why where the two disagree. Every number is muscle_core's.
"""

from __future__ import annotations

import html
import math

from muscle_core.measurement import GrowthFit
from muscle_core.stability import StabilityReport

from .runner import Outcome
from .views import NOT_COMPUTED

__all__ = ["COMPUTING", "headline", "kinked_bounds", "measured_text", "status_html", "why"]

#: the panel while a first page's own settings are computed
COMPUTING = '<div class="status" data-verdict="computing"><b>Computing these settings…</b></div>'

_GREEN, _RED, _AMBER = "#1a7f37", "#c62828", "#b26a00"


def _num(x: float | None, unit: str = "", digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    # + 0.0: a zero without its sign (an undamped rate of -0.0 read "-0 1/s")
    return f"{x + 0.0:.{digits}g}{' ' + unit if unit else ''}"


def kinked_bounds(rep: StabilityReport) -> tuple[float, float] | None:
    """The one-sided bounds of the growth rate, if they differ (a kinked F_V); else None."""
    lo, hi = rep.growth_rate_bounds
    if math.isfinite(lo) and math.isfinite(hi) and lo != hi:
        return lo, hi
    return None


def measured_text(fit: GrowthFit | None, rate: float) -> str:
    """The measured rate with its window, and whether that window is a linear phase."""
    if fit is None:
        return _num(rate, "1/s")
    if not math.isfinite(fit.rate):
        return f"n/a: {html.escape(fit.reason)}"
    window = f"{_num(fit.rate, '1/s')} over t = {fit.t_start:.3g}&ndash;{fit.t_stop:.3g} s"
    window += f" ({fit.frames} frames)"
    if fit.linear:
        text = f"{window}: linear phase"
    else:
        text = f"{window}: no linear phase, forces {100 * fit.nonlinearity:.2g} % from linear"
    # the core's own words on the window, on hover
    return f'<span class="growth-window" title="{html.escape(fit.reason)}">{text}</span>'


def why(out: Outcome, word: str) -> str | None:
    """One line on why linear theory and the run disagree; None where they agree.

    On the strips where a F_A < 0 (sfu near 0.40-0.43 and 1.69-1.72) the reason is said
    also for a run the budget stopped: its first frames already show the saturation."""
    rep, v, res = out.report, out.verdict, out.result
    assert rep is not None and v is not None and res is not None
    grows = v.state in ("splits", "grows")
    if not rep.stable and v.state in ("settles", "oscillates"):
        lam = res.chain.lambda_m
        if any(a <= lam <= b for a, b in res.chain.muscle.negative_damping()):
            ends = "settles into a bounded oscillation" if v.state == "oscillates" else "decays"
            return (
                "Linear theory: unstable, because a F_A &lt; 0 here makes the damping "
                f"∂F/∂ε̇ negative. The run {ends}: F_V is flat beyond its sloped part, so "
                "the negative damping saturates once the strain rates leave it."
            )
    if word == "stopped" or v.state == "failed" or rep.neutral:
        return None  # an unfinished run says nothing yet; neutral: neither would grow
    if grows != (not rep.stable):
        return (
            "The run and the linear theory disagree: the perturbation may be too large "
            "for linear theory, or t_end too short."
        )
    return None


def headline(out: Outcome) -> str:
    """'splits', 'stable', 'undecided' (the run neither split nor settled by t_end),
    'stopped' (it used up the server's budget before t_end) or 'failed' (the solver
    could not go on, or start: the status says why)."""
    v = out.verdict
    if v is None:
        return "n/a"
    if out.stopped:
        return "stopped"
    if v.state == "failed":
        return "failed"
    if v.split:
        return "splits"
    return "stable" if v.stable else "undecided"


def status_html(out: Outcome, *, server_ms: float | None = None) -> str:
    """The panel for one outcome. ``server_ms``: the whole update, if measured."""
    if out.result is None or out.report is None:
        msg = html.escape(out.error or "no result")
        return f'<div class="status" data-verdict="error"><b>{NOT_COMPUTED}</b> {msg}</div>'
    word = headline(out)
    colour = {"splits": _RED, "stable": _GREEN}.get(word, _AMBER)
    rep, v, res = out.report, out.verdict, out.result
    assert v is not None  # compute() sets it whenever it sets result
    chain = res.chain
    linear = rep.word
    done = f"t = {_num(float(res.t[-1]), 's')} of {_num(chain.t_end, 's')} done"
    if word == "stopped":
        detail = f"{out.stopped_text} ({done})"
    elif word == "failed":
        detail = f"the solver could not go on ({done}): {html.escape(res.message)}"
    elif word == "splits":
        detail = f"two groups form; the spread grew 10-fold by t = {_num(v.time_to_split, 's')}"
    elif word == "stable":
        detail = "the spread of the stretches dies out"
    else:
        detail = f"the spread changes but has not grown 10-fold by t_end = {_num(chain.t_end, 's')}"
    crit = out.critical
    dips = [f"[{a:.3f}, {b:.3f}]" for a, b in out.dips]
    on_dip = any(a < chain.lambda_m < b for a, b in out.dips)
    solver = res.solver_info()
    if res.success:
        ok = "reached t_end"
    elif out.stopped:
        ok = f"stopped by the server's budget: {html.escape(res.message)}"
    else:
        ok = f"FAILED: {html.escape(res.message)}"
    bounds = kinked_bounds(rep)
    rows = [
        (
            "Linear theory (damped)",
            f"{linear}: max Re ω = {_num(rep.growth_rate_predicted, '1/s')}"
            + (" (piecewise-linear chain, converged)" if bounds else ""),
        ),
    ]
    if bounds:
        rows.append(
            (
                "One-sided bounds",
                f'<span class="growth-bounds">[{_num(bounds[0])}, {_num(bounds[1])}] 1/s</span>'
                " (all shortening, all lengthening)",
            )
        )
    rows += [
        ("Measured growth rate", measured_text(out.growth, out.growth_measured)),
        ("Run verdict", f'<span class="run-state">{html.escape(v.state)}</span>'),
        ("Paper's undamped max Re ω", _num(rep.growth_rate_undamped, "1/s")),
        ("Time to split", _num(v.time_to_split, "s") if v.time_to_split is not None else "never"),
        ("Slope ∂F/∂λ at λ_M", f"{rep.slope:+.3g} F0" + (" (on the dip)" if on_dip else "")),
        ("Re_MSK", _num(out.re_msk, digits=3)),
        ("Dips of the total curve", ", ".join(dips) if dips else "none"),
        (
            "Critical χ_BM",
            _num(crit.chi, digits=3)
            + (f" (binds at λ = {crit.stretch:.3f})" if crit and crit.stretch is not None else "")
            if crit
            else "n/a",
        ),
        (
            "Solver",
            f"{html.escape(str(solver['name']))}, {ok}; {solver['steps']} steps, "
            f"{solver['rhs_evaluations']} RHS, {solver['jacobian_evaluations']} Jacobians, "
            f"{1e3 * float(solver['wall_seconds']):.0f} ms",
        ),
    ]
    muscle = chain.muscle
    # the settings answered: two settings can round to the same figures, and a status that
    # did not change would not say that the page has answered (nor be re-sent at all)
    rows.append(
        (
            "Settings",
            f'<span class="answered">λ_M = {chain.lambda_m:g}, χ_BM = {muscle.chi_bm:g}, '
            f"N = {chain.segments}, κ/σ₀ = {muscle.kappa_ratio:g}</span>",
        )
    )
    if server_ms is not None:
        rows.append(
            (
                "Server update",
                f"{server_ms:.0f} ms (compute {1e3 * out.timings.get('compute', 0):.0f} ms)",
            )
        )
    table = "".join(f'<tr><th scope="row">{k}</th><td>{val}</td></tr>' for k, val in rows)
    reason = why(out, word)
    warn = "" if reason is None else f'<p class="why" style="color:{_AMBER}">{reason}</p>'

    return (
        f'<div class="status" data-verdict="{word}">'
        f'<div class="verdict" style="font-size:2.1em;font-weight:700;color:{colour}">'
        f"{word.upper()}</div>"
        f'<div class="verdict-detail" style="margin-bottom:0.4em">{detail}</div>'
        f"{warn}"
        f'<table class="status-table">{table}</table></div>'
    )
