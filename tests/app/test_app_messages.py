"""What a move sends back (issue 8, item 2): the controls' echo with the answer, in one
message, unchanged columns left off, and an answer from another thread handed to the
session's loop."""

import threading

import numpy as np
from bokeh.document import Document
from bokeh.document.events import ColumnDataChangedEvent
from manual_executor import ManualExecutor

from muscle_core import figures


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


def test_only_changed_columns_are_sent():
    from muscle_dashboard.live import LiveFigure

    muscle_data = figures.force_length_data(__import__("muscle_core").Muscle())
    fig = LiveFigure(figures.with_lambda_m(muscle_data, 1.2), "(a) Force-length")
    doc = Document()
    doc.add_root(fig.block())
    sent: list[tuple[str, ...]] = []
    doc.on_change(
        lambda e: (
            sent.append(tuple(sorted(e.cols or ())))
            if isinstance(e, ColumnDataChangedEvent)
            else None
        )
    )
    fig.show(figures.with_lambda_m(muscle_data, 1.25))  # made afresh, as each request does
    # the marker's fixed end and the notes' positions, colours and alignment stay
    assert sorted(sent) == [("stretch",), ("text", "x")]
    shown = [t for t in fig.data.layers["lambda_note"]["text"] if t]  # then empty rows
    assert shown == [" λ_M = 1.25"]
    sent.clear()
    fig.show(figures.with_lambda_m(muscle_data, 1.25))
    assert sent == []


def test_a_column_equal_but_for_nan_bits_or_signed_zero_is_sent():
    from muscle_dashboard.live import _same

    a = np.array([0.0, np.nan, 1.0])
    assert _same(a.copy(), a)
    assert not _same(np.array([-0.0, np.nan, 1.0]), a)
    assert not _same(a[:2].copy(), a)
    assert not _same(a.astype(np.float32), a)
    assert _same(["a", "b"], ["a", "b"]) and not _same(["a"], ["b"])
    assert not _same([1.0], [1.0])  # only lists of text are compared


def test_the_busy_indicator_is_a_timer_shown_only_for_a_slow_answer(document):
    pool = ManualExecutor()
    dash = _served_like(document, pool)
    timers = []

    class Loop:
        def call_later(self, delay, callback):
            timers.append((delay, callback))

    dash._loop = Loop()  # as served: no Bokeh timeout callback per move
    dash.controls.lambda_m.slider.value = 1.3
    assert [delay for delay, _ in timers] == [0.25] and not dash.spinner.visible
    timers[0][1]()  # 250 ms on, no answer yet
    assert dash.spinner.visible
    pool.finish(0)
    assert not dash.spinner.visible
    dash.controls.lambda_m.slider.value = 1.35
    pool.finish(1)  # answered within the delay
    timers[1][1]()
    assert not dash.spinner.visible


def test_the_busy_indicator_shows_by_its_text_not_by_visible(document):
    """A Div shown or hidden makes BokehJS lay out the page again and repaint every plot:
    62 ms of the page's script per toggle against 0.6 ms for a text change
    (benchmarks/browser_answer.py with the delay forced to 1 ms). No model's ``visible``
    changes on the way; the indicator's text does, in the document."""
    import panel as pn
    from bokeh.document.events import ModelChangedEvent
    from muscle_dashboard.dashboard import Dashboard

    pool = ManualExecutor()
    dash = Dashboard(executor=pool)
    document.add_root(pn.Column(*dash.sidebar(), *dash.main()).get_root(document))
    dash.echo_with_answer = True  # as served
    assert dash.spinner.models().document is document
    timers = []

    class Loop:
        def call_later(self, delay, callback):
            timers.append((delay, callback))

    dash._loop = Loop()
    changes = []
    document.on_change(
        lambda e: (
            changes.append((e.model, e.attr, e.new)) if isinstance(e, ModelChangedEvent) else None
        )
    )
    dash.controls.lambda_m.slider.value = 1.3
    timers[0][1]()

    def indicator_texts():
        return [new for m, attr, new in changes if attr == "text" and m is dash.spinner.models()]

    assert len(indicator_texts()) == 1 and "Computing" in indicator_texts()[0]  # shown
    pool.finish(0)
    assert indicator_texts()[1:] == [""]  # hidden with the answer
    assert [c for c in changes if c[1] == "visible"] == []
    assert not dash.spinner.visible


def test_an_answer_from_a_worker_thread_goes_to_the_loop_before_the_document():
    from muscle_dashboard.dashboard import Dashboard

    dash = Dashboard(executor=None)
    calls: list[tuple[str, int]] = []
    scheduled = []

    class Doc:
        session_context = object()

        def add_next_tick_callback(self, cb):
            calls.append(("document", threading.get_ident()))

    class Loop:
        def add_callback(self, cb):
            calls.append(("loop", threading.get_ident()))
            scheduled.append(cb)

    dash._doc, dash._loop, dash._loop_thread = Doc(), Loop(), threading.get_ident()
    worker = threading.Thread(target=dash._dispatch, args=(lambda: None,))
    worker.start()
    worker.join()
    assert calls == [("loop", worker.ident)]  # the document is not touched from there
    scheduled[0]()  # the loop runs it
    assert calls[-1] == ("document", threading.get_ident())
    dash._dispatch(lambda: None)  # on the loop itself: straight to the document
    assert calls[-1] == ("document", threading.get_ident()) and len(calls) == 3
    dash._doc = None
