"""Served, a page is built in steps: without its three live figures, then (one per turn
of the event loop, app/main.py) the figures, then the stage with them (Dashboard.defer_figures)."""

import panel as pn
from bokeh.document import Document
from bokeh.models import Plot
from muscle_dashboard.dashboard import Dashboard


def _plots(doc: Document) -> set[str]:
    return {c for m in doc.models if isinstance(m, Plot) for c in m.css_classes}


def _page(**kw):
    doc = Document()
    dash = Dashboard(executor=None, defer_figures=True, **kw)
    doc.add_root(pn.Column(*dash.sidebar(), *dash.main()).get_root(doc))
    return doc, dash


def _laid_out(root, model) -> bool:
    """Is ``model`` among the children of the page's layouts (not only referenced)?"""
    seen, todo = set(), [root]
    while todo:
        m = todo.pop()
        if m is model:
            return True
        if id(m) in seen:
            continue
        seen.add(id(m))
        for name in ("children", "tabs", "child", "objects"):
            v = getattr(m, name, None) if name in getattr(m, "properties", lambda: ())() else None
            if v is None:
                continue
            for c in v if isinstance(v, list) else [v]:
                todo.append(c[-1] if isinstance(c, tuple) else c)
    return False


def test_the_page_first_holds_neither_status_nor_figures_then_both():
    doc, dash = _page()
    assert not dash.figures_built and dash.build_live is not None
    assert not _plots(doc) & {"view-force_length", "view-spectrum", "view-chain"}
    status = dash.status.models()
    # a verdict is never on the page without the views it is about
    assert not any(_laid_out(r, status) for r in doc.roots)
    dash.build_live()
    assert dash.figures_built and dash.build_live is None
    assert {"view-force_length", "view-spectrum", "view-chain"} <= _plots(doc)
    assert any(_laid_out(r, status) for r in doc.roots)  # beside the chain
    assert 'data-verdict="splits"' in dash.status.object
    dash.chain.lambda_m = 0.9  # and the page answers as always
    assert dash.current.snapshot.lambda_m == 0.9 and dash.verdict == "stable"


def test_an_answer_before_the_figures_builds_them_with_it():
    doc, dash = _page()
    dash.chain.lambda_m = 0.9  # arrives before the next tick: the figures are made now
    assert dash.figures_built and dash.verdict == "stable"
    assert dash.chain_view.result is dash.current.result
    dash.build_live()  # the tick then puts those figures on the page
    assert {"view-force_length", "view-spectrum", "view-chain"} <= _plots(doc)
    assert dash.chain_view.result is dash.current.result


def test_a_session_that_ends_before_its_figures_builds_none():
    _doc, dash = _page()
    dash.release()
    assert not dash.figures_built


def test_the_figures_stay_after_switching_tabs():
    """Panel's dynamic Tabs re-show a tab's first model (the stage without figures) if
    the pane's object was replaced; the stage is filled in place instead."""
    doc = Document()
    dash = Dashboard(executor=None, defer_figures=True)
    main = dash.main()
    doc.add_root(pn.Column(*dash.sidebar(), *main).get_root(doc))
    tabs = next(o for o in main if isinstance(o, pn.Tabs))
    dash.build_live()
    status = dash.status.models()
    tabs.active = 1
    tabs.active = 0
    assert {"view-force_length", "view-spectrum", "view-chain"} <= _plots(doc)
    assert any(_laid_out(r, status) for r in doc.roots)


def test_the_figures_are_built_one_a_call_then_none():
    _doc, dash = _page()
    made = []
    for _ in range(Dashboard.LIVE_FIGURES):
        assert dash.build_figure()
        made.append(
            sum(f is not None for f in (dash._force_length, dash._spectrum, dash._chain_view))
        )
    assert made == [1, 2, 3] and dash.figures_built
    assert not dash.build_figure()


def test_steps_in_turns_let_ready_io_be_handled_between_them():
    """A served page's build steps (app/main.py): a socket that became readable during
    one step is read before the next step runs (a next-tick chain would run it first)."""
    import socket

    from tornado.ioloop import IOLoop

    _doc, dash = _page()
    loop = IOLoop()
    dash._loop = loop
    reader, writer = socket.socketpair()
    order = []

    def on_readable(fd, events):
        reader.recv(1)
        order.append("io")

    def first():
        order.append(1)
        writer.send(b"x")  # another session's message arrives

    def second():
        order.append(2)
        loop.add_callback(loop.stop)

    loop.add_handler(reader.fileno(), on_readable, IOLoop.READ)
    loop.add_callback(lambda: dash.in_turns([first, second]))
    try:
        loop.start()
    finally:
        loop.remove_handler(reader.fileno())
        loop.close()
        reader.close()
        writer.close()
    assert order == [1, "io", 2]


def test_a_step_that_fails_leaves_the_others_to_run(caplog):
    """Served, a failing step is reported (Dashboard._dispatch) and the page's later steps,
    e.g. the stage's fill, still run."""
    from tornado.ioloop import IOLoop

    _doc, dash = _page()
    loop = IOLoop()
    dash._loop = loop
    ran = []

    def broken():
        ran.append("broken")
        raise RuntimeError("a figure could not be built")

    def last():
        ran.append("last")
        loop.add_callback(loop.stop)

    def start():
        try:
            dash.in_turns([broken, last])
        except RuntimeError:
            ran.append("raised")

    loop.add_callback(start)
    loop.call_later(10.0, loop.stop)  # without the later step, the test ends here
    try:
        loop.start()
    finally:
        loop.close()
    assert ran == ["broken", "raised", "last"]
