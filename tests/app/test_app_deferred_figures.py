"""Served, a page is built in two steps: without its three live figures, then (on the
event loop's next tick, app/main.py) with them (Dashboard.defer_figures)."""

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


def test_the_page_first_holds_the_status_then_the_figures():
    doc, dash = _page()
    assert not dash.figures_built and dash.build_live is not None
    assert not _plots(doc) & {"view-force_length", "view-spectrum", "view-chain"}
    assert 'data-verdict="splits"' in dash.status.object  # the status is there at once
    status = dash.status.models()
    dash.build_live()
    assert dash.figures_built and dash.build_live is None
    assert {"view-force_length", "view-spectrum", "view-chain"} <= _plots(doc)
    assert doc.get_model_by_id(status.id) is status  # the same model, beside the chain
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
