"""The Protocols tab (issue 12): built when first opened, shows what muscle_core computes,
refuses bad values by name and range, never shows a superseded run.

Expected values come from muscle_core called directly (Experiment, run,
force_enhancement, heterogeneity.draw) with the same settings, never from the app.
"""

import html
import re

import numpy as np
import panel as pn
import pytest
from manual_executor import ManualExecutor
from muscle_dashboard import protocols_view as pv
from muscle_dashboard import runner
from muscle_dashboard.dashboard import Dashboard
from muscle_dashboard.runner import STOPPED, RunBudget

from muscle_core import Muscle
from muscle_core.cli import build_chain, parser
from muscle_core.experiment import Experiment, run
from muscle_core.heterogeneity import draw
from muscle_core.measures import force_enhancement
from muscle_core.protocol_cli import build_experiment
from muscle_core.protocols import builtin

PROTOCOL_TAB = 3


@pytest.fixture(autouse=True)
def _fresh_cache():
    pv.OUTCOMES.clear()
    yield
    pv.OUTCOMES.clear()


def _open(dash):
    dash.tabs.active = PROTOCOL_TAB
    return dash.protocols


def _control(view, name):
    (c,) = [c for c in view.controls if c.name == name]
    c.models()
    return c


def _column(view, figure, layer, column):
    return np.asarray(getattr(view, figure).figure.drawn.sources[layer].data[column], float)


def _row(view, heading):
    m = re.search(
        rf'<th scope="row">{re.escape(heading)}</th><td>(.*?)</td>', view.measures.text, re.S
    )
    assert m, view.measures.text
    return html.unescape(re.sub(r"<[^>]+>", "", m.group(1)))


def _direct(protocol="stretch-hold", n=50, strength_cov=0.05, length_cov=0.0, seed=0, **kw):
    het = draw(n, strength_cov=strength_cov, length_cov=length_cov, seed=seed)
    exp = Experiment(builtin(protocol), Muscle(), n, het, perturbation=0.01, **kw)
    return exp, run(exp)


def test_the_tab_is_built_only_when_first_opened(dashboard):
    tab = dashboard.tabs.objects[PROTOCOL_TAB]
    assert dashboard.tabs._names[PROTOCOL_TAB] == "Protocols"
    assert dashboard._protocols is None and not tab.objects
    dashboard.tabs.active = 1  # another tab: still not built
    assert dashboard._protocols is None and not tab.objects
    dashboard.tabs.active = PROTOCOL_TAB
    assert dashboard._protocols is not None and len(tab.objects) == 1
    view = dashboard._protocols
    assert view.current is not None and view.current.error is None
    dashboard.tabs.active = 0
    dashboard.tabs.active = PROTOCOL_TAB  # opened again: the same view, not rebuilt
    assert dashboard._protocols is view and len(tab.objects) == 1


def test_a_run_shows_the_force_trace_and_measures_muscle_core_computes(dashboard):
    view = _open(dashboard)
    exp, res = _direct()
    np.testing.assert_allclose(_column(view, "force", "run0", "t"), res.t)
    np.testing.assert_allclose(_column(view, "force", "run0", "force"), res.muscle_force, rtol=1e-9)
    np.testing.assert_allclose(_column(view, "cov", "run0", "cov"), res.cov, rtol=1e-9, atol=1e-12)
    fe = force_enhancement(exp, res)
    ref = fe["reference"]
    np.testing.assert_allclose(_column(view, "force", "run1", "force"), ref.muscle_force, rtol=1e-9)
    text = _row(view, "Residual force enhancement")
    shown = float(text.split("%")[0])
    assert shown == pytest.approx(fe["enhancement_percent"], rel=2e-3)
    assert fe["enhancement_percent"] > 5  # the dip: the stretched chain has split
    split = res.split()
    assert split["split"]
    assert f"at t = {split['time_to_split']:.3g} s" in _row(view, "Split")
    assert f"{split['long_segments']} long segments" in _row(view, "Split")
    assert _row(view, "Force at t_end").startswith(f"{res.muscle_force[-1]:.4g} N")


def test_changed_settings_run_again_with_those_settings(dashboard):
    view = _open(dashboard)
    _control(view, "protocol")._set("heidlauf2017")
    _control(view, "segments")._set(20)
    _control(view, "titin")._set(2.24)
    _control(view, "velocity_jump")._set("affine")
    exp, res = _direct("heidlauf2017", 20, titin_stiffness=2.24, velocity_jump="affine")
    np.testing.assert_allclose(_column(view, "force", "run0", "force"), res.muscle_force, rtol=1e-9)
    cov = _column(view, "cov", "run0", "cov")
    np.testing.assert_allclose(cov, res.cov, rtol=1e-9, atol=1e-12)
    # with the stabiliser the CoV stays bounded (Heidlauf 2017, Fig. 10)
    assert not res.split()["split"] and "none" in _row(view, "Split")
    stretch = _column(view, "trajectories", "lambda_m", "stretch")
    np.testing.assert_allclose(stretch, exp.protocol.lambda_m(res.t))
    # the dashboard's muscle is the protocol's: chi_BM on the other tabs changes the run
    dashboard.muscle.chi_bm = 0.0015
    assert view.current.request.experiment().muscle.chi_bm == 0.0015
    # ... once this tab is on screen again: a hidden tab runs nothing
    dashboard.tabs.active = 0
    dashboard.muscle.chi_bm = 0.0
    assert view.current.request.experiment().muscle.chi_bm == 0.0015
    dashboard.tabs.active = PROTOCOL_TAB
    assert view.current.request.experiment().muscle.chi_bm == 0.0
    np.testing.assert_allclose(_column(view, "force", "run0", "force"), res.muscle_force, rtol=1e-9)


@pytest.mark.parametrize(
    ("name", "raw", "message"),
    [
        ("segments", 500, "segments must be a whole number in [3, 100]; got 500"),
        ("strength_cov", 0.5, "strength_cov must be a number in [0, 0.3]; got 0.5"),
        ("length_cov", -0.1, "length_cov must be a number in [0, 0.3]; got -0.1"),
        ("titin", 101, "titin must be a number in [0, 100]; got 101"),
        ("perturbation", 0.0, "perturbation must be a number in (0, 0.1]; got 0"),
        ("heterogeneity_seed", 1.5, "heterogeneity_seed must be a whole number in [0, 4294967295]"),
        ("protocol", "sprint", "protocol must be one of isometric, ramp-stretch"),
    ],
)
def test_bad_values_are_refused_with_their_name_and_range(dashboard, name, raw, message):
    view = _open(dashboard)
    before = getattr(view.settings, name)
    shown = view.current
    assert not _control(view, name)._set(raw)
    assert view.messages.visible and message in html.unescape(view.messages.object)
    assert getattr(view.settings, name) == before and view.current is shown


def test_a_negative_zero_is_shown_as_zero(dashboard):
    view = _open(dashboard)
    _control(view, "titin")._set(1.0)
    pv.OUTCOMES.clear()  # else the run at k_T = 0 (equal to -0) answers from the cache
    assert _control(view, "titin")._set("-0")  # in range: typed as such in the box
    assert _row(view, "Titin k_T").startswith("0 F0;")
    assert _control(view, "titin").box.value == 0


def test_a_superseded_run_is_stopped_and_never_shown(document):
    pool = ManualExecutor()
    dash = Dashboard(executor=pool)
    pn.Column(*dash.main()).get_root(document)
    view = _open(dash)
    assert view.current is None and view.busy.visible  # the first run waits in the pool
    _control(view, "titin")._set(1.5)  # a newer request: the first run is asked to stop
    (first, newer) = pool.waiting(pv.compute_protocol)
    assert pool.jobs[first][2][1].is_set() and not pool.jobs[newer][2][1].is_set()
    pool.finish(newer)
    assert view.current.request["titin"] == 1.5 and not view.busy.visible
    force = _column(view, "force", "run0", "force").copy()
    pool.finish(first)  # its cancel flag is set: it stops at once, and is stale anyway
    assert view.current.request["titin"] == 1.5
    np.testing.assert_array_equal(_column(view, "force", "run0", "force"), force)
    assert view.jobs.newest.superseded == 1
    # an answer that arrives after a newer request went out is not shown either
    _control(view, "titin")._set(2.0)
    _control(view, "titin")._set(2.5)
    (older, newest) = pool.waiting(pv.compute_protocol)
    pool.finish(older)
    assert view.current.request["titin"] == 1.5
    pool.finish(newest)
    assert view.current.request["titin"] == 2.5
    # settings computed before (by any session) are shown at once, without the pool
    jobs = len(pool.jobs)
    _control(view, "titin")._set(1.5)
    assert len(pool.jobs) == jobs and view.current.request["titin"] == 1.5
    np.testing.assert_array_equal(_column(view, "force", "run0", "force"), force)
    dash.release()


@pytest.mark.parametrize("start", ["rest", "uniform"])
def test_the_start_is_the_one_chosen(dashboard, start):
    # optimal lengths that differ: at rest the lengths vary as they do, at one length not
    view = _open(dashboard)
    _control(view, "segments")._set(12)
    _control(view, "length_cov")._set(0.1)
    _control(view, "start")._set(start)
    _, res = _direct(n=12, length_cov=0.1, start=start)
    cov = _column(view, "cov", "run0", "cov")
    np.testing.assert_allclose(cov, res.cov, rtol=1e-9, atol=1e-12)
    assert (cov[0] > 5.0) == (start == "rest")
    assert ("--start uniform" in view.current.request.cli()) == (start == "uniform")


def test_a_run_over_the_budget_stops_and_gives_the_cli_command(dashboard, monkeypatch):
    monkeypatch.setattr(runner, "BUDGET", RunBudget(seconds=60.0, steps=300))
    view = _open(dashboard)
    out = view.current
    assert out.stopped and out.result.t[-1] < out.result.experiment.protocol.t_end
    msg = html.unescape(view.messages.object)
    assert STOPPED in msg and "use the CLI" in msg
    command = msg.split("use the CLI: ")[1]
    assert command.startswith("muscle-core simulate --protocol stretch-hold --segments 50")
    # the command runs these very settings
    args = parser().parse_args(command.split()[1:])
    exp = build_experiment(args, build_chain(args))
    mine = out.request.experiment()
    assert exp.protocol.to_dict() == mine.protocol.to_dict()
    for field in ("segments", "heterogeneity", "titin_stiffness", "perturbation", "seed"):
        assert getattr(exp, field) == getattr(mine, field), field
    assert exp.velocity_jump == mine.velocity_jump
    assert exp.start == mine.start


def test_a_stopped_run_s_message_goes_with_the_next_run(dashboard, monkeypatch):
    monkeypatch.setattr(runner, "BUDGET", RunBudget(seconds=60.0, steps=300))
    view = _open(dashboard)
    assert view.current.stopped and STOPPED in html.unescape(view.messages.object)
    monkeypatch.setattr(runner, "BUDGET", RunBudget(seconds=60.0, steps=20_000))
    _control(view, "segments")._set(12)
    assert not view.current.stopped
    assert not view.messages.visible


class _DyingWorkers:
    """Stands in for the worker processes: each call's future is finished by the test."""

    def __init__(self):
        self.calls = []

    def call(self, fn, *args):
        from concurrent.futures import Future

        self.calls.append((Future(), args))
        return self.calls[-1][0], lambda: None


def test_a_protocol_run_whose_worker_died_runs_once_more(document):
    from concurrent.futures.process import BrokenProcessPool

    dash = Dashboard(executor=ManualExecutor())
    pn.Column(*dash.main()).get_root(document)
    view = _open(dash)
    workers = view.processes = _DyingWorkers()
    view.request()
    # killed under the run (out of memory, say): not the settings' fault, so once more
    workers.calls[0][0].set_exception(BrokenProcessPool("terminated abruptly"))
    assert len(workers.calls) == 2 and view.busy.visible
    assert not view.messages.visible
    (req,) = workers.calls[1][1]
    workers.calls[1][0].set_result(pv.compute_protocol(req))
    assert view.current is not None and view.current.request == req
    assert not view.busy.visible
    # settings whose run kills its worker again are reported, once, and not retried
    _control(view, "titin")._set(1.5)
    workers.calls[2][0].set_exception(BrokenProcessPool("terminated abruptly"))
    workers.calls[3][0].set_exception(BrokenProcessPool("terminated abruptly"))
    assert len(workers.calls) == 4 and not view.busy.visible
    assert "BrokenProcessPool" in view.messages.object
    dash.release()
