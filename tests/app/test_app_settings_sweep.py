"""Settings far from the paper's, drawn at random over every link field's whole range.

Each draw is what a link (or the page's boxes) may set. Whatever it is, the dashboard
shows a run, or says why it stopped (its budget) or why the solver could not run it:
never "Could not compute", never an exception, and no numpy warning on the way. Such a
sweep found the overdamped model refused by the page (every run asked for method
"auto") and an overflow in De Groote's inverse force-velocity curve at a small
activation.
"""

from __future__ import annotations

import dataclasses
import html
import random
import warnings

import pytest
from muscle_dashboard import runner
from muscle_dashboard.urlstate import URL_FIELDS, DashboardLimits

from muscle_core import Muscle

#: the draws: a fixed seed, so that a failure names a setting that can be run again
SEED, DRAWS = 20261224, 24


def _parameter(name: str):
    owner, pname = URL_FIELDS[name]
    return DashboardLimits.param[pname] if pname in DashboardLimits.param else owner.param[pname]


def _draw(rng: random.Random, name: str):
    """A value of field ``name``: either end of its range (a quarter of the draws), a
    log-uniform one for the positive scales, else uniform; any of a selector's choices."""
    p = _parameter(name)
    if getattr(p, "objects", None):
        return rng.choice(list(p.objects))
    lo, hi = p.bounds
    inclusive = getattr(p, "inclusive_bounds", (True, True))
    r = rng.random()
    if r < 0.12:
        v = lo
    elif r < 0.24:
        v = hi
    elif name in ("chi_bm", "kappa_ratio", "perturbation", "t_end"):
        v = lo + (hi - lo) * 10 ** rng.uniform(-6, 0)
    else:
        v = rng.uniform(lo, hi)
    if isinstance(p.default, int) and not isinstance(p.default, bool):
        v = round(v)
    if v == lo and not inclusive[0]:
        v = lo + (hi - lo) * 1e-6
    if v == hi and not inclusive[1]:
        v = hi - (hi - lo) * 1e-6
    return v


def _settings():
    rng = random.Random(SEED)
    for _ in range(DRAWS):
        s = {name: _draw(rng, name) for name in URL_FIELDS}
        # most draws at sizes a class uses, so that the sweep stays a few seconds
        s["segments"] = rng.choice([3, 4, 17, 50]) if rng.random() < 0.8 else s["segments"]
        s["t_end"] = rng.choice([0.5, 2.0, 6.0]) if rng.random() < 0.8 else s["t_end"]
        yield s


@pytest.mark.timeout(300)
def test_any_settings_are_shown_or_stopped_with_a_reason(dashboard, monkeypatch):
    # a stopped run costs a second
    monkeypatch.setattr(runner, "BUDGET", dataclasses.replace(runner.BUDGET, seconds=1.0))
    muscle_fields = set(Muscle.param)
    for settings in _settings():
        runner.FIGURES.clear()
        runner.RUNS.clear()
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # any numpy warning fails the draw
            with dashboard.hold():
                dashboard.muscle.param.update(
                    **{k: v for k, v in settings.items() if k in muscle_fields}
                )
                dashboard.chain.param.update(
                    **{k: v for k, v in settings.items() if k not in muscle_fields}
                )
        out = dashboard.current
        assert out.error is None and out.result is not None, (settings, out.error)
        shown = dashboard.messages.object or ""
        assert "Could not compute" not in shown, (settings, shown)
        if out.stopped:
            assert "Run stopped" in shown, (settings, shown)
        elif out.verdict.state == "failed":  # e.g. no active force for the overdamped model
            assert "Run failed" in shown, (settings, shown)
            assert html.escape(out.result.message) in shown, (settings, shown)
        else:
            assert out.result.status == 0, (settings, out.result.message)
