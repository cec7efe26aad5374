"""The first page: settings whose results are not cached are computed off the event loop.

A served page is drawn at once (from the defaults' cached results, under the loading
overlay, the status saying it is computing) and updated when the wanted settings' run
is done; a run that fails falls back to the defaults, visibly.
"""

import numpy as np
import panel as pn
from manual_executor import ManualExecutor
from muscle_dashboard import runner
from muscle_dashboard.dashboard import Dashboard

from muscle_core import Chain, Muscle, simulate


def _wanted():
    # settings no other test computes, so that nothing of them is cached
    muscle = Muscle(kappa_ratio=7.3)
    return muscle, Chain(muscle, lambda_m=0.85, segments=13, t_end=2.5)


def _loading(dash):
    return [dash.loading, *(p.loading for p in dash.panes)]


def test_settings_not_cached_are_computed_after_the_page_is_drawn(document):
    runner.RUNS.clear()
    muscle, chain = _wanted()
    assert not runner.is_cached(runner.Snapshot.of(0, muscle, chain))
    pool = ManualExecutor()
    dash = Dashboard(muscle=muscle, chain=chain, executor=pool, defer_first=True)
    pn.Column(*dash.sidebar(), *dash.main()).get_root(document)

    # drawn before any work on the wanted settings: it waits on the pool (and the map,
    # on its tab, is not built until the tab is opened)
    assert len(pool.waiting(runner.compute)) == 1
    assert pool.waiting(runner.compute_map) == []
    assert 'data-verdict="computing"' in dash.status.object
    assert all(_loading(dash)) and dash.spinner.visible
    # the widgets show the wanted settings from the start
    assert dash.controls.lambda_m.value == 0.85 and dash.controls.segments.value == 13

    pool.finish(runner.compute)
    assert 'data-verdict="stable"' in dash.status.object and dash.verdict == "stable"
    assert not any(_loading(dash)) and not dash.spinner.visible
    run = simulate(
        Chain(Muscle(kappa_ratio=7.3), lambda_m=0.85, segments=13, t_end=2.5), method="auto"
    )  # the dashboard's solver choice
    np.testing.assert_allclose(dash.current.result.stretch, run.stretch, rtol=1e-12)
    assert dash.chain_view.player.end == run.t.size - 1
    # the map tab: the defaults' map at once, this muscle's when it is computed
    assert "N = 17" in dash.map_view.figure.data.title and dash.map_loading
    pool.finish(runner.compute_map)
    assert "N = 13" in dash.map_view.figure.data.title
    assert not dash.map_loading
    dash.release()
    runner.RUNS.clear()


def test_cached_settings_are_drawn_at_once(document):
    muscle, chain = _wanted()
    runner.compute(runner.Snapshot.of(0, muscle, chain))
    runner.compute_map(runner.Snapshot.of(0, muscle, chain))
    pool = ManualExecutor()
    dash = Dashboard(muscle=muscle, chain=chain, executor=pool, defer_first=True)
    pn.Column(*dash.main()).get_root(document)
    assert pool.jobs == []
    assert 'data-verdict="stable"' in dash.status.object
    assert not any(_loading(dash))
    assert "N = 13" in dash.map_view.figure.data.title
    dash.release()
    runner.RUNS.clear()


def test_a_first_run_that_fails_falls_back_to_the_defaults(document):
    runner.RUNS.clear()
    muscle, chain = _wanted()
    pool = ManualExecutor()
    dash = Dashboard(muscle=muscle, chain=chain, executor=pool, defer_first=True)
    pn.Column(*dash.main()).get_root(document)
    pool.finish(
        runner.compute, lambda snap, _cancel: runner.Outcome(snap, error="ValueError: boom")
    )
    assert dash.messages.visible
    assert "ValueError: boom" in dash.messages.object
    assert "showing defaults" in dash.messages.object
    assert (chain.lambda_m, chain.segments, muscle.kappa_ratio) == (
        Chain.param.lambda_m.default,
        Chain.param.segments.default,
        Muscle.param.kappa_ratio.default,
    )
    # one new request, for the defaults, then their verdict
    assert len(pool.waiting(runner.compute)) == 1
    pool.finish(runner.compute)
    assert 'data-verdict="splits"' in dash.status.object
    assert not any(_loading(dash))
    dash.release()
    runner.RUNS.clear()
