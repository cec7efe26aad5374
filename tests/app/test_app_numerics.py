"""Issue 10's numbers in the status view: bounds of a kinked force-velocity curve, the
measured rate with its window, the run's verdict, and why prediction and run differ.

Expected values come from muscle_core called directly on a freshly built chain: the
one-sided bounds from the two one-sided damped spectra (every root, not the closed-form
two-mode rate the report uses), the measured rate from growth_fit of a separate run.
"""

import html
import re

import numpy as np
import pytest

from muscle_core import Chain, Muscle
from muscle_core.measurement import growth_fit
from muscle_core.results import simulate
from muscle_core.stability import damped_spectrum, report, verdict


def _set(dash, *, curves="sfu", **chain):
    with dash.hold():
        dash.muscle.curves = curves
        for name, value in chain.items():
            setattr(dash.chain, name, value)


def _row(status_html: str, heading: str) -> str:
    """The text of the status table's row ``heading`` (tags stripped), or ''."""
    m = re.search(
        rf'<th scope="row">{re.escape(heading)}[^<]*</th><td>(.*?)</td>', status_html, re.S
    )
    return html.unescape(re.sub(r"<[^>]+>", "", m.group(1))) if m else ""


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


def test_a_kinked_curve_shows_its_one_sided_bounds_and_the_converged_rate(dashboard):
    _set(dashboard, curves="thelen2003", lambda_m=1.22)
    shown = dashboard.status.object
    chain = Chain(Muscle(curves="thelen2003"), lambda_m=1.22)
    sides = sorted(
        float(damped_spectrum(chain, side=s).real.max()) for s in ("shortening", "lengthening")
    )
    assert sides[0] < sides[1]  # thelen2003: slope 5 shortening, 10 lengthening
    bounds = _numbers(_row(shown, "One-sided bounds"))[:2]
    assert bounds == pytest.approx(sides, rel=2e-3)  # three digits on screen
    predicted = report(chain).growth_rate_predicted
    assert sides[0] < predicted < sides[1]
    linear = _row(shown, "Linear theory (damped)")
    assert "converged" in linear
    assert _numbers(linear)[0] == pytest.approx(predicted, rel=2e-3)


def test_a_smooth_curve_shows_no_bounds(dashboard):
    _set(dashboard, curves="sfu", lambda_m=1.22)
    assert _row(dashboard.status.object, "Linear theory (damped)")
    assert "One-sided bounds" not in dashboard.status.object
    assert "converged" not in dashboard.status.object


@pytest.mark.parametrize(("curves", "lam"), [("sfu", 1.45), ("thelen2003", 1.22)])
def test_the_measured_rate_its_window_and_the_verdict_are_the_cores(dashboard, curves, lam):
    _set(dashboard, curves=curves, lambda_m=lam)
    shown = dashboard.status.object
    # the run by the dashboard's solver choice ("auto": Rodas3 for the sfu curves at N = 17)
    fit = growth_fit(simulate(Chain(Muscle(curves=curves), lambda_m=lam), method="auto"))
    text = _row(shown, "Measured growth rate")
    m = re.match(r"(\S+) 1/s over t = (\S+)\u2013(\S+) s \((\d+) frames\): (no )?linear", text)
    assert m, text
    rate, t0, t1, frames = (float(g) for g in m.groups()[:4])
    assert rate == pytest.approx(fit.rate, rel=2e-3)
    assert (t0, t1) == pytest.approx((fit.t_start, fit.t_stop), rel=2e-3, abs=1e-9)
    assert frames == fit.frames
    assert (m.group(5) is None) == fit.linear
    assert f'title="{html.escape(fit.reason)}"' in shown  # the core's words on the window
    state = verdict(simulate(Chain(Muscle(curves=curves), lambda_m=lam), method="auto")).state
    assert _row(shown, "Run verdict") == state


def test_the_negative_damping_strip_says_why_the_run_does_not_grow(dashboard):
    # sfu at lambda_M = 1.70: a F_A < 0, linear theory unstable (+559 1/s); the run
    # oscillates within bounds (0.1 s shows it; a 6-s run exceeds the server's budget)
    _set(dashboard, curves="sfu", lambda_m=1.70, t_end=0.1)
    shown = dashboard.status.object
    assert "unstable" in _row(shown, "Linear theory (damped)")
    assert _row(shown, "Run verdict") == "oscillates"
    (line,) = re.findall(r'<p class="why"[^>]*>(.*?)</p>', shown)
    assert "F_A &lt; 0" in line and "saturates" in line and "bounded oscillation" in line
    # off the strips the same disagreement line does not appear
    _set(dashboard, curves="sfu", lambda_m=1.45, t_end=6.0)
    assert 'class="why"' not in dashboard.status.object


def _map_cells(dash):
    (cds,) = dash.map_view.figure.layer_sources("growth")
    g = cds.data
    rows, cols = np.asarray(g["image"][0]).shape
    lam = g["x"][0] + (np.arange(cols) + 0.5) * g["dw"][0] / cols
    chi = g["y"][0] + (np.arange(rows) + 0.5) * g["dh"][0] / rows
    return lam, chi, g


def test_the_map_hover_shows_the_bounds_of_a_kinked_curve_only(dashboard):
    dashboard.muscle.curves = "thelen2003"
    lam, chi, g = _map_cells(dashboard)
    tips = dict(dashboard.map_view.hover.tooltips)
    assert "one-sided bounds" in tips and "growth rate" in tips
    lower, upper = np.asarray(g["lower"][0]), np.asarray(g["upper"][0])
    for at_lam, at_chi in ((1.22, 0.0), (1.08, 0.0002), (0.9, 0.001)):
        j, i = int(np.argmin(abs(lam - at_lam))), int(np.argmin(abs(chi - at_chi)))
        chain = Chain(Muscle(curves="thelen2003", chi_bm=round(chi[i], 12)), lambda_m=lam[j])
        sides = sorted(
            float(damped_spectrum(chain, side=s).real.max()) for s in ("shortening", "lengthening")
        )
        assert (lower[i, j], upper[i, j]) == pytest.approx(sides, rel=1e-9, abs=1e-12)
        assert lower[i, j] < upper[i, j]
    dashboard.muscle.curves = "sfu"  # a smooth F_V: one damping, no bounds to show
    _, _, g = _map_cells(dashboard)
    assert "lower" not in g
    assert "one-sided bounds" not in dict(dashboard.map_view.hover.tooltips)


def test_without_damping_the_status_and_the_spectrum_say_neutral(dashboard):
    """chi_BM = 1: the base material alone, no damping; the spectrum is on the imaginary
    axis, and neither the status nor the spectrum's title call it unstable."""
    with dashboard.hold():
        dashboard.muscle.chi_bm = 1.0
        dashboard.chain.lambda_m = 0.5
        dashboard.chain.segments = 3
    chain = Chain(Muscle(chi_bm=1.0), lambda_m=0.5, segments=3)
    assert np.all(damped_spectrum(chain).real == 0.0)  # the core's own spectrum
    shown = dashboard.status.object
    assert "neutral (no damping)" in _row(shown, "Linear theory (damped)")
    assert 'class="why"' not in shown  # no disagreement claimed with the run
    assert "neutral (no damping)" in dashboard.spectrum.current.title


def test_two_settings_that_round_alike_have_different_statuses(dashboard):
    """At lambda_M = 0.94, chi_BM 0.005 and 0.0059 give the same three-digit figures in
    every row but the solver's time; the status names the settings it answers, so an
    answer always changes it (an unchanged status is not even sent to the browser)."""
    shown = []
    for chi in (0.005, 0.0059):
        with dashboard.hold():
            dashboard.chain.lambda_m = 0.94
            dashboard.muscle.chi_bm = chi
        shown.append(dashboard.status.object)
    rows = [re.sub(r"\d+ ms", "", s) for s in shown]  # the solver's and the update's times
    assert rows[0] != rows[1]
    assert _row(shown[1], "Settings") == "λ_M = 0.94, χ_BM = 0.0059, N = 17, κ/σ₀ = 5"
