"""A live figure must show exactly what a fresh drawing of the same data shows.

The reference is a new Bokeh plot drawn from the last PlotData alone
(``muscle_core.figures.bokeh.draw``); the live one was drawn from the first and then
updated in place (changed columns only, title, ranges, ticks, colour range).
"""

import numpy as np
import pytest
from bokeh.document import Document
from bokeh.document.events import ColumnDataChangedEvent
from figure_summary import summary
from muscle_dashboard.live import LiveFigure
from muscle_dashboard.views import ChainView

from muscle_core import Chain, Muscle, figures, simulate
from muscle_core.figures.bokeh import BokehFigure, draw
from muscle_core.sweep import stability_map


def _live_after(datas, document):
    fig = BokehFigure(datas[0])
    document.add_root(fig.figure)
    for data in datas[1:]:
        fig.update(data)
    return fig


def _fresh(data):
    return draw(data).figure


def _check(datas, document):
    fig = _live_after(datas, document)
    assert summary(fig.figure) == summary(_fresh(datas[-1]))
    # and the state really changed on the way
    assert summary(_fresh(datas[0])) != summary(_fresh(datas[-1]))
    return fig


def _changed_columns(document, fig, data):
    """{data layer: columns sent} when ``fig`` shows ``data``."""
    events = []
    document.callbacks.on_change(events.append)
    fig.update(data)
    layer_of = {id(src): name for name, src in fig.sources.items()}
    out: dict[str, set[str]] = {}
    for e in events:
        if isinstance(e, ColumnDataChangedEvent):
            out.setdefault(layer_of[id(e.model)], set()).update(e.cols or [])
    return out


def test_force_length_update_matches_fresh_drawing(document):
    # chi_BM = 0 has two dips (one unremovable below 1); chi = 0.002 and another family
    # change the dips, the title, the critical point and the y range.
    states = [
        (Muscle(), 1.15),
        (Muscle(chi_bm=0.002, curves="thelen2003"), 0.85),
        (Muscle(), None),
        (Muscle(chi_bm=0.0005), 1.3),
    ]
    _check([figures.force_length_data(m, lam) for m, lam in states], document)


def test_spectrum_update_matches_fresh_drawing_with_hover_columns_and_ticks(document):
    datas = [
        figures.spectrum_data(Chain(Muscle(), lambda_m=1.15, segments=17)),
        figures.spectrum_data(Chain(Muscle(chi_bm=0.002), lambda_m=0.85, segments=900)),
    ]
    assert datas[0].xticks != datas[1].xticks  # N = 900 reaches further decades
    fig = _check(datas, document)
    names = {
        k for layer in summary(fig.figure)["layers"] if layer[0] == "Scatter" for k, _ in layer[1]
    }
    assert {"re", "im", "mode"} <= names  # what the hover tooltips read


def test_trajectories_update_matches_fresh_drawing(document):
    runs = [
        simulate(Chain(Muscle(), lambda_m=lam, segments=n)) for lam, n in ((1.15, 17), (0.85, 5))
    ]
    datas = [figures.trajectory_data(runs[0], 0.0), figures.trajectory_data(runs[1], 1.5)]
    _check(datas, document)


def test_chain_frames_update_matches_fresh_drawing(document):
    first = simulate(Chain(Muscle(), lambda_m=1.15, segments=17))
    other = simulate(Chain(Muscle(), lambda_m=1.45, segments=9))
    datas = [
        figures.chain_frame(first, 0),
        figures.chain_frame(first, 150),
        figures.chain_frame(other, 7),
    ]
    _check(datas, document)


def test_stability_map_update_matches_fresh_drawing(document):
    datas = [
        figures.map_data(stability_map(), 1.15, 0.0),
        figures.map_data(
            stability_map(Chain(Muscle(curves="degroote2016"), segments=40)), 1.3, 1e-3
        ),
    ]
    _check(datas, document)


@pytest.mark.parametrize("frame", [0, 57, 200])
def test_player_frame_matches_fresh_chain_drawing(document, frame):
    result = simulate(Chain(Muscle(), lambda_m=1.15, segments=17))
    view = ChainView(result)
    document.add_root(view.models())
    view.player.value = frame  # as the browser's clock or a drag of the frame slider
    assert view.frame == frame
    (live,) = view.figure.bokeh_figures()
    assert summary(live) == summary(_fresh(figures.chain_frame(result, frame)))
    assert f'data-frame="{frame}"' in view.readout.text


def test_many_updates_keep_the_glyphs(document):
    datas = [
        figures.spectrum_data(Chain(Muscle(chi_bm=chi), lambda_m=lam, segments=17))
        for lam, chi in ((1.15, 0), (0.85, 0), (1.2, 0.0005), (1.45, 0), (1.0, 0.002), (1.3, 0))
    ]
    fig = BokehFigure(datas[0])
    document.add_root(fig.figure)
    renderers = list(fig.figure.renderers)
    for data in datas[1:]:
        fig.update(data)
        assert list(fig.figure.renderers) == renderers  # the same glyphs, none added or hidden
        assert summary(fig.figure) == summary(_fresh(data))


def test_a_lambda_m_move_sends_only_the_marker_and_its_note(document):
    base = figures.force_length_data(Muscle())
    fig = BokehFigure(figures.with_lambda_m(base, 1.15))
    document.add_root(fig.figure)
    sent = _changed_columns(document, fig, figures.with_lambda_m(base, 0.9))
    # the curves, the dips, their notes and the critical point are not sent again
    assert set(sent) == {"lambda_m", "lambda_note"}
    # ... and drawn on the plot's overlay canvas: BokehJS repaints them alone
    moving = [r for r in fig.renderers if getattr(r, "level", None) == "overlay"]
    assert {fig.sources["lambda_m"], fig.sources["lambda_note"]} == {r.data_source for r in moving}
    (marker,) = [fig.sources["lambda_m"]]
    np.testing.assert_array_equal(marker.data["stretch"], [0.9, 0.9])
    assert summary(fig.figure) == summary(_fresh(figures.with_lambda_m(base, 0.9)))


def test_a_player_frame_sends_only_what_moves(document):
    result = simulate(Chain(Muscle(), lambda_m=1.15, segments=17))
    first = figures.chain_frame(result, 0)
    numbers = first.layers["segments"]["segment"]
    fig = BokehFigure(first)
    document.add_root(fig.figure)
    frame = figures.chain_frame(result, 10, clim=first.clim, segments=numbers)
    sent = _changed_columns(document, fig, frame)
    assert sent == {"segments": {"left", "right", "stretch"}, "masses": {"x"}}


def test_the_plot_carries_the_title_and_the_heading_stays():
    # a Div whose text changes makes BokehJS lay the whole page out again: the heading is
    # constant, the title (which follows the settings) is drawn on the plot's canvas
    fig = LiveFigure(figures.force_length_data(Muscle(), 1.15), "(a) Force-length")
    assert fig.heading.text == "(a) Force-length"
    assert "critical χ_BM" in fig.figure.title.text
    fig.show(figures.force_length_data(Muscle(chi_bm=0.002), 1.15))
    assert "χ_BM = 0.002" in fig.figure.title.text
    assert fig.heading.text == "(a) Force-length"


def test_data_of_another_kind_is_refused(document):
    fig = BokehFigure(figures.force_length_data(Muscle(), 1.15))
    document.add_root(fig.figure)
    other = figures.spectrum_data(Chain())
    with pytest.raises(ValueError, match="data must be a force_length PlotData"):
        fig.update(other)
    with pytest.raises(ValueError, match="layers must be among"):
        fig.data.with_layers(bogus={})


def test_a_new_document_gets_its_own_figure():
    """A Bokeh model lives in one document: each session draws its own (shared data)."""
    data = figures.force_length_data(Muscle(), 1.15)
    a, b = BokehFigure(data), BokehFigure(data)
    Document().add_root(a.figure)
    Document().add_root(b.figure)
    assert summary(a.figure) == summary(b.figure)
    assert a.sources["curves"].data["total"] is b.sources["curves"].data["total"]  # shared


def test_a_title_in_a_narrow_column_is_broken_after_commas():
    from muscle_dashboard.live import wrap_title

    title = (
        "λ_M = 1.15, N = 17, χ_BM = 0: unstable\nmax Re ω: damped 1.4 1/s, undamped 1.72e+03 1/s"
    )
    lines = wrap_title(title, 38).split("\n")
    assert lines == [
        "λ_M = 1.15, N = 17, χ_BM = 0: unstable",
        "max Re ω: damped 1.4 1/s,",
        "undamped 1.72e+03 1/s",
    ]
    assert wrap_title(title, 80) == title
    fig = LiveFigure(figures.force_length_data(Muscle(), 1.15), "(a)", title_chars=30)
    assert all(len(line) <= 31 for line in fig.figure.title.text.split("\n")[:-1])
    fig.show(figures.force_length_data(Muscle(chi_bm=0.002), 1.15))
    assert "\n" in fig.figure.title.text and "χ_BM = 0.002" in fig.figure.title.text


def test_a_live_figure_keeps_its_text_rows_its_title_lines_and_its_colour_bar_border():
    """BokehJS lays the page out again when a frame changes size, and its Text glyph failed
    when a layer's row count changed (LiveFigure): the drawn figure keeps both."""
    from muscle_dashboard.live import COLORBAR_BORDER, TEXT_ROWS

    fig = LiveFigure(figures.force_length_data(Muscle(), 1.15), "(a)")
    notes = fig.drawn.sources["notes"].data
    assert len(notes["text"]) == len(notes["x"]) == TEXT_ROWS
    for chi in (0.001, 0.0002, 0.0):
        want = figures.force_length_data(Muscle(chi_bm=chi), 1.15).layers["notes"]
        fig.show(figures.force_length_data(Muscle(chi_bm=chi), 1.15))
        notes = fig.drawn.sources["notes"].data
        assert all(len(v) == TEXT_ROWS for v in notes.values())
        # the notes muscle_core writes, then rows that draw nothing
        k = len(want["text"])
        assert list(notes["text"][:k]) == want["text"] and set(notes["text"][k:]) <= {""}
        np.testing.assert_array_equal(notes["x"][:k], want["x"])
        assert np.isnan(notes["x"][k:]).all()
        # what the views and the downloads read is muscle_core's, without the padding
        assert fig.data.layers["notes"]["text"] == want["text"]

    from muscle_core.stability import report

    def spectrum_of(chi):
        chain = Chain(Muscle(chi_bm=chi))
        return figures.spectrum_data(chain, report(chain))

    side = LiveFigure(spectrum_of(0.0), "(b)", title_chars=38, title_lines=4)
    for chi in (0.0, 0.0002, 1.0):
        side.show(spectrum_of(chi))
        assert side.figure.title.text.count("\n") == 3  # 4 lines, whichever the title
        assert spectrum_of(chi).title.split(", ")[0] in side.figure.title.text
    assert side.figure.min_border_right != COLORBAR_BORDER  # no colour bar
    chain = LiveFigure(figures.chain_frame(simulate(Chain(Muscle())), 0), "(c)")
    assert chain.figure.min_border_right == COLORBAR_BORDER
