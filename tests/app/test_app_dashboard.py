"""View tests: a control change produces the new data in the plot objects.

Every expected value is computed here from muscle_core directly on freshly built model
objects (not read back from the dashboard), and compared with what the live Bokeh
figures hold.
"""

import numpy as np
import pytest
from bokeh.models import GlyphRenderer
from manual_executor import ManualExecutor
from muscle_dashboard import dashboard as dashboard_module
from muscle_dashboard import jobs, runner

from muscle_core import Chain, Muscle, simulate
from muscle_core.stability import damped_spectrum, undamped_spectrum


def _figure(view):
    (fig,) = view.figure.bokeh_figures()
    return fig


def _columns(fig, *names):
    """Visible glyph data sources that have all of ``names``."""
    return [
        r.data_source.data
        for r in fig.renderers
        if isinstance(r, GlyphRenderer)
        and r.visible
        and all(n in r.data_source.data for n in names)
    ]


def _layer(view, name):
    """The data of layer ``name`` of a view's (single) live figure."""
    (cds,) = view.figure.layer_sources(name)
    return cds.data


def _marker(view, layer="lambda_m", column="stretch"):
    """Where a vertical marker line stands (its x), or None if it has no points."""
    xs = set(np.asarray(_layer(view, layer)[column], float).tolist())
    assert len(xs) <= 1, xs
    return xs.pop() if xs else None


def test_lambda_m_change_redraws_every_view(dashboard):
    dashboard.chain.lambda_m = 0.85
    assert dashboard.verdict == "stable"
    assert 'data-verdict="stable"' in dashboard.status.object
    before = {np.round(x, 9) for x in _columns(_figure(dashboard.spectrum), "re")[0]["re"]}

    dashboard.chain.lambda_m = 1.15
    assert dashboard.verdict == "splits"
    assert 'data-verdict="splits"' in dashboard.status.object

    # (b) the plotted eigenvalues are the damped and undamped spectra of the new chain
    chain = Chain(Muscle(), lambda_m=1.15, segments=17)
    expected = np.concatenate([damped_spectrum(chain), undamped_spectrum(chain)])
    shown = np.concatenate(
        [
            np.asarray(d["re"]) + 1j * np.asarray(d["im"])
            for d in _columns(_figure(dashboard.spectrum), "re")
        ]
    )
    assert shown.size == expected.size
    np.testing.assert_allclose(np.sort_complex(shown), np.sort_complex(expected), rtol=1e-12)
    assert before != {np.round(x, 9) for x in shown.real[: shown.size // 2]}
    assert max(shown.real) > 0 > max(damped_spectrum(Chain(Muscle(), lambda_m=0.85)).real)

    # (a) the lambda_M marker moved
    assert _marker(dashboard.force_length) == 1.15

    # (d) the trajectories are the new run's stretches (NaN-separated curves), the run
    # by the dashboard's solver choice ("auto")
    run = simulate(Chain(Muscle(), lambda_m=1.15, segments=17), method="auto")
    ys = np.concatenate(
        [np.asarray(_layer(dashboard.trajectories, f"bin{k}")["stretch"], float) for k in range(8)]
    )
    ys = ys[np.isfinite(ys)]
    np.testing.assert_allclose(np.sort(ys), np.sort(run.stretch.ravel()), rtol=1e-9)

    # (f) the map's marker is at the new setting
    current = _layer(dashboard.map_view, "current")
    assert (list(current["lambda_m"]), list(current["chi_bm"])) == ([1.15], [0.0])

    # (c) the chain's bars: lengths l_i l_s, all of them adding up to lambda_M L_opt
    quad = _columns(_figure(dashboard.chain_view), "left", "right")[0]
    widths = np.asarray(quad["right"]) - np.asarray(quad["left"])
    frame = dashboard.chain_view.player.value
    np.testing.assert_allclose(widths, run.stretch[frame] * 0.3 / 17, rtol=1e-9)
    assert widths.sum() == pytest.approx(1.15 * 0.3, rel=1e-9)


def test_chi_bm_and_family_change_the_force_length_curve(dashboard):
    dashboard.muscle.param.update(chi_bm=0.002, curves="degroote2016")
    muscle = Muscle(chi_bm=0.002, curves="degroote2016")
    sc = muscle.static_curve()
    curves = _layer(dashboard.force_length, "curves")
    np.testing.assert_allclose(curves["stretch"], sc.stretch, rtol=1e-12)
    np.testing.assert_allclose(curves["total"], sc.total, rtol=1e-12)
    assert "degroote2016" in dashboard.force_length.figure.figure.title.text
    # chi_BM = 0.002 is above this family's critical value: no dip on l >= 1 is shaded
    assert muscle.critical_chi().chi < 0.002
    assert dashboard.verdict == "stable"


def test_segments_change_resizes_chain_and_spectrum(dashboard):
    dashboard.chain.segments = 40
    shown = sum(len(d["re"]) for d in _columns(_figure(dashboard.spectrum), "re"))
    assert shown == 4 * 39  # 2(N-1) damped + 2(N-1) undamped
    quad = _columns(_figure(dashboard.chain_view), "left", "right")[0]
    assert len(quad["left"]) == 40


def test_the_overdamped_model_shows_its_own_run(dashboard):
    # the overdamped chain has methods of its own: the dashboard's choice for the
    # inertial chain ("auto": Rodas3 or CVODE) must not be asked of it
    dashboard.chain.param.update(model="overdamped", lambda_m=1.15)
    assert dashboard.current.error is None, dashboard.current.error
    assert "Could not compute" not in (dashboard.messages.object or "")
    run = simulate(Chain(Muscle(), lambda_m=1.15, segments=17, model="overdamped"))
    quad = _columns(_figure(dashboard.chain_view), "left", "right")[0]
    widths = np.asarray(quad["right"]) - np.asarray(quad["left"])
    frame = dashboard.chain_view.player.value
    np.testing.assert_allclose(widths, run.stretch[frame] * 0.3 / 17, rtol=1e-9)
    assert dashboard.current.result.n_steps == run.n_steps


@pytest.mark.parametrize("model", ["inertial", "overdamped"])
@pytest.mark.parametrize("curves", ["sfu", "degroote2016", "thelen2003"])
def test_every_choice_of_model_and_curves_is_computed(dashboard, model, curves):
    # each choice the page offers runs (no "Could not compute"): the kind of gap the
    # overdamped model fell into, for every pair of the two choice controls
    with dashboard.hold():
        dashboard.muscle.curves = curves
        dashboard.chain.model = model
    out = dashboard.current
    assert out.error is None and out.result is not None, out.error
    assert dict(out.snapshot.chain)["model"] == model
    assert out.result.status == 0, out.result.message


def test_a_run_the_solver_cannot_start_is_called_failed_and_says_why(dashboard):
    # all base material (chi_BM = 1): no active force, which the overdamped balance needs
    with dashboard.hold():
        dashboard.muscle.chi_bm = 1.0
        dashboard.chain.model = "overdamped"
    assert dashboard.verdict == "failed"
    assert dashboard.current.result.n_steps == 0
    shown = dashboard.messages.object
    assert shown.startswith("<b>Run failed:</b>") and "a*F_A(l) &gt; 0" in shown
    assert 'data-verdict="failed"' in dashboard.status.object
    assert "FAILED" in dashboard.status.object and "grows" not in dashboard.status.object


def test_a_message_about_an_earlier_run_goes_when_the_next_run_is_shown(dashboard):
    with dashboard.hold():
        dashboard.muscle.chi_bm = 1.0
        dashboard.chain.model = "overdamped"
    assert dashboard.messages.object.startswith("<b>Run failed:</b>")
    with dashboard.hold():
        dashboard.muscle.chi_bm = 0.0015
        dashboard.chain.model = "inertial"
    assert dashboard.verdict == "stable"
    assert not dashboard.messages.visible  # the failure was of the run before
    # a refusal of a typed value is about the input: it stays through the next run
    dashboard.controls.segments.box.value = 5000
    dashboard.chain.lambda_m = 1.2
    assert dashboard.current.snapshot.lambda_m == 1.2
    assert dashboard.messages.visible
    assert dashboard.messages.object.startswith("<b>Not applied:</b>")


def test_player_moves_chain_marker_and_readout(dashboard):
    dashboard.chain.lambda_m = 1.15
    result = dashboard.current.result
    dashboard.chain_view.player.value = 120
    t = float(result.t[120])
    assert _marker(dashboard.trajectories, "marker", "t") == pytest.approx(t)
    quad = _columns(_figure(dashboard.chain_view), "left", "right")[0]
    # the bars' right edges: the cumulative segment lengths l_i l_s at that frame
    np.testing.assert_allclose(quad["right"], np.cumsum(result.stretch[120] * 0.3 / 17), rtol=1e-12)
    assert 'data-frame="120"' in dashboard.chain_view.readout.text
    # a new run keeps the player's frame and puts the marker at that frame's time
    dashboard.chain.seed = 3
    assert dashboard.chain_view.player.value == 120
    assert _marker(dashboard.trajectories, "marker", "t") == pytest.approx(t)


def test_perturb_again_draws_a_new_start(dashboard):
    first = dashboard.current.result.stretch[0].copy()
    dashboard.controls.next_seed()  # the "Perturb again" button's callback
    assert dashboard.chain.seed == 1
    np.testing.assert_allclose(
        dashboard.current.result.stretch[0], Chain(Muscle(), seed=1).initial_stretch()
    )
    assert not np.allclose(first, dashboard.current.result.stretch[0])


def test_presets_set_the_paper_cases(dashboard):
    dashboard.chain.segments = 30
    dashboard.apply_preset({"lambda_m": 1.15, "chi_bm": 0.0015})
    assert (dashboard.chain.lambda_m, dashboard.muscle.chi_bm, dashboard.chain.segments) == (
        1.15,
        0.0015,
        17,
    )
    assert dashboard.verdict == "stable"  # Fig. 6: the base material stabilises 1.15
    assert dashboard.controls.chi_bm.value == 0.0015  # the widget follows the model


def test_bad_settings_keep_the_session_and_say_why(dashboard, monkeypatch):
    dashboard.chain.lambda_m = 0.85
    shown = dashboard.status.object

    def broken(chain, **kw):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(runner, "simulate", broken)
    runner.RUNS.clear()
    dashboard.chain.lambda_m = 0.9
    assert dashboard.messages.visible
    assert "solver exploded" in dashboard.messages.object
    assert dashboard.status.object == shown  # the old, correct views stay
    monkeypatch.setattr(runner, "simulate", simulate)
    dashboard.chain.lambda_m = 1.15
    assert dashboard.verdict == "splits"


def test_solver_failure_is_reported_in_the_status(dashboard, monkeypatch):
    def failing(chain, **kw):
        res = simulate(chain)
        res.success, res.message = False, "too much work"
        return res

    monkeypatch.setattr(runner, "simulate", failing)
    runner.RUNS.clear()
    dashboard.chain.lambda_m = 1.2
    assert "FAILED: too much work" in dashboard.status.object
    runner.RUNS.clear()


def test_newest_request_wins_and_loading_shows(document):
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    pool = ManualExecutor()
    dash = Dashboard(executor=pool)
    pn.Column(*dash.main()).get_root(document)
    assert dash.verdict == "splits"  # the default lambda_M = 1.15

    dash.chain.lambda_m = 1.45  # runs
    assert dash.spinner.visible and dash.scheduler.busy
    dash.chain.lambda_m = 1.3  # waits
    dash.chain.lambda_m = 0.85  # replaces the waiting one
    assert len(pool.jobs) == 1
    pool.finish(0)  # the 1.45 run ends: stale, not shown; the 0.85 one starts
    assert dash.verdict == "splits"
    assert _marker(dash.force_length) == 1.15  # still the first, shown, request's
    assert len(pool.jobs) == 2 and dash.spinner.visible
    pool.finish(1)
    assert dash.verdict == "stable"
    assert _marker(dash.force_length) == 0.85
    assert not dash.spinner.visible and not dash.loading
    assert dash.scheduler.superseded == 2  # 1.3 never ran, 1.45 was never shown


def test_a_stale_outcome_never_replaces_a_fresher_one():
    delivered = []
    sched = jobs.Scheduler(delivered.append, executor=None)
    snap = lambda i: runner.Snapshot.of(i, Muscle(), Chain())  # noqa: E731
    sched.submit(snap)
    sched.submit(snap)
    assert [o.id for o in delivered] == [1, 2]
    # an outcome for request 1 arriving late (e.g. from a slow worker) is dropped
    sched._finish(snap(1), runner.Outcome(snap(1)))
    assert [o.id for o in delivered] == [1, 2]


def test_dashboard_module_has_no_physics():
    """The app arranges muscle_core: no numerics beyond what it imports."""
    import inspect

    src = inspect.getsource(dashboard_module)
    for forbidden in ("np.linalg", "solve_ivp", "np.gradient", "sqrt("):
        assert forbidden not in src


def test_every_figure_keeps_its_own_axis_ranges(dashboard):
    """No view shares a range with another (Panel links axes of the same dimension)."""
    dashboard.chain.lambda_m = 1.3
    views = {
        "force_length": (dashboard.force_length, (0.4, 1.75)),
        "trajectories": (dashboard.trajectories, (0.0, dashboard.chain.t_end)),
        "chain": (dashboard.chain_view, (-0.02 * 1.3 * 0.3, 1.02 * 1.3 * 0.3)),
        "map": (dashboard.map_view, (0.395, 1.755)),
    }
    for name, (view, xlim) in views.items():
        fig = _figure(view)
        data = view.figure.data
        assert (fig.x_range.start, fig.x_range.end) == pytest.approx(xlim), name
        assert (fig.x_range.start, fig.x_range.end) == pytest.approx(data.xlim), name
        assert (fig.y_range.start, fig.y_range.end) == pytest.approx(data.ylim), name
    ranges = [r for v, _ in views.values() for r in (_figure(v).x_range, _figure(v).y_range)]
    assert len({id(r) for r in ranges}) == len(ranges)


def test_an_ended_session_frees_its_dashboard():
    """Nothing process-wide keeps a dashboard alive once its page has gone."""
    import gc
    import weakref

    from muscle_dashboard.dashboard import Dashboard

    dash = Dashboard(executor=None)
    dash.chain.lambda_m = 1.2
    ref = weakref.ref(dash)
    dash.release()  # what the session-destroyed callback does
    del dash
    gc.collect()
    assert ref() is None
    # (without release(), Panel 1.9.4's editable sliders' jscallbacks keep it alive)


def test_a_run_that_could_not_be_computed_is_not_called_a_refusal(dashboard):
    from muscle_dashboard.runner import Outcome, Snapshot

    snap = Snapshot.of(99, dashboard.muscle, dashboard.chain)
    dashboard._show(Outcome(snap, error="the server's worker process stopped during this run"))
    shown = dashboard.messages.object
    assert shown.startswith("<b>Could not compute:</b>") and "worker process stopped" in shown
    assert "Not applied" not in shown


def test_the_slow_motion_button_follows_the_split_without_bokehs_disabled(dashboard):
    """Greyed out by a class for a run that does not split: a change of Bokeh's
    ``disabled`` re-renders the button and lays out the whole page in the browser."""
    player = dashboard.chain_view.player
    dashboard.chain.lambda_m = 1.15  # on the dip: splits
    assert dashboard.verdict == "splits" and player.slow_motion_on
    dashboard.chain.lambda_m = 0.85
    assert dashboard.verdict == "stable" and not player.slow_motion_on
    assert player.greyed.css and not player.slow.disabled
    dashboard.chain.lambda_m = 1.15
    assert player.slow_motion_on and not player.greyed.css and not player.slow.disabled


def test_a_page_without_a_session_shows_a_threads_answer_on_its_own_loop():
    """Panel's /liveness builds the app on the server's loop without a session; its runs'
    answers came back on the worker pool's thread and were shown there, beside the
    loop's work (once, a traceback in a probe). Now they are shown on the loop."""
    import asyncio
    import threading

    seen: list[int] = []

    async def main() -> None:
        dash = dashboard_module.Dashboard(executor=None)
        loop_thread = threading.get_ident()
        done = asyncio.Event()

        def show() -> None:
            seen.append(threading.get_ident())
            done.set()

        t = threading.Thread(target=dash._dispatch, args=(show,))
        t.start()
        t.join()
        await asyncio.wait_for(done.wait(), 5)
        assert seen == [loop_thread]

    asyncio.run(main())
    # no loop: in place, as before (scripts and the in-process tests)
    dashboard_module.Dashboard(executor=None)._dispatch(lambda: seen.append(threading.get_ident()))
    assert seen[-1] == threading.get_ident()


def test_a_zero_rate_shows_without_a_sign():
    # De Groote's stiff overdamped chain has an undamped max Re of -0.0: "-0 1/s" before
    from muscle_dashboard.status import _num

    assert _num(-0.0, "1/s") == "0 1/s"
    assert _num(-2.5e-3, "1/s") == "-0.0025 1/s" and _num(None) == "n/a"
