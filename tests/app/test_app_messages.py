"""What a move sends back (issue 8, item 2): the controls' echo with the answer, in one
message."""

from manual_executor import ManualExecutor


def _served_like(document, executor):
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    dash = Dashboard(executor=executor)
    pn.Column(*dash.sidebar(), *dash.main()).get_root(document)
    dash.echo_with_answer = True  # as served
    return dash


def test_a_move_is_echoed_by_the_other_widget_with_its_answer(document):
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.45  # the browser's move
    assert dash.chain.lambda_m == 1.45  # requested at once
    assert lam.box.value == 1.15  # the box follows with the answer
    pool.finish(0)
    assert dash.current.snapshot.lambda_m == 1.45 and lam.box.value == 1.45
    assert not lam.stale
    # a typed value: the slider follows with the answer
    chi = dash.controls.chi_bm
    chi.box.value = 0.002
    assert dash.muscle.chi_bm == 0.002 and chi.slider.value == 0.0
    pool.finish(1)
    assert chi.slider.value == 0.002 and chi.box.value == 0.002


def test_an_echo_is_shown_with_a_failed_answer_too(document):
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    lam = dash.controls.lambda_m
    lam.slider.value = 1.3
    future, _fn, args = pool.jobs[0]
    from muscle_dashboard.runner import Outcome

    future.set_result(Outcome(args[0], error="boom"))
    assert dash.messages.visible and lam.box.value == 1.3


def test_a_refused_value_puts_the_box_back_at_once(document):
    dash = _served_like(document, ManualExecutor())
    seg = dash.controls.segments
    seg.box.value = 5000
    assert seg.box.value == 17 and dash.chain.segments == 17


def test_a_preset_moves_the_controls_with_its_answer(document):
    dash = _served_like(document, None)  # computed at once: the answer is shown inside
    dash.apply_preset({"lambda_m": 1.3, "chi_bm": 0.0015})
    assert dash.controls.lambda_m.box.value == 1.3
    assert dash.controls.chi_bm.slider.value == 0.0015
    assert not any(c.stale for c in dash.controls.widgets.values())
