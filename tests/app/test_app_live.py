"""A streamed figure must show exactly what a fresh render of the same data shows.

The reference is an independent path: ``hv.render`` of ``figures.plot(data)`` into a new
Bokeh figure, through HoloViews' own data handling, with none of the streaming (column
routes, skipped layers, range and tick updates) of ``muscle_dashboard.live``.
"""

import holoviews as hv
import numpy as np
import pytest
from bokeh.document import Document
from figure_summary import summary
from muscle_dashboard.live import StreamedFigure, install
from muscle_dashboard.views import ChainView

from muscle_core import Chain, Muscle, figures, simulate
from muscle_core.sweep import stability_map

install()


def _live_after(datas, document):
    fig = StreamedFigure(datas[0])
    fig.pane.get_root(document)
    for data in datas[1:]:
        fig.show(data)
    (bokeh_fig,) = fig.bokeh_figures()
    return fig, bokeh_fig


def _fresh(data):
    return hv.render(figures.plot(data), backend="bokeh")


def _check(datas, document):
    fig, live = _live_after(datas, document)
    assert summary(live) == summary(_fresh(datas[-1]))
    # and the state really changed on the way
    assert summary(_fresh(datas[0])) != summary(_fresh(datas[-1]))
    return fig, live


def test_force_length_stream_matches_fresh_render(document):
    # chi_BM = 0 has two dips (one unremovable below 1); chi = 0.002 and another family
    # change the dips, the title, the critical point and the y range.
    states = [
        (Muscle(), 1.15),
        (Muscle(chi_bm=0.002, curves="thelen2003"), 0.85),
        (Muscle(), None),
        (Muscle(chi_bm=0.0005), 1.3),
    ]
    _check([figures.force_length_data(m, lam) for m, lam in states], document)


def test_spectrum_stream_matches_fresh_render_with_hover_columns_and_ticks(document):
    datas = [
        figures.spectrum_data(Chain(Muscle(), lambda_m=1.15, segments=17)),
        figures.spectrum_data(Chain(Muscle(chi_bm=0.002), lambda_m=0.85, segments=900)),
    ]
    assert datas[0].xticks != datas[1].xticks  # N = 900 reaches further decades
    _fig, live = _check(datas, document)
    names = {k for layer in summary(live)["layers"] if layer[0] == "Scatter" for k, _ in layer[1]}
    assert {"re", "im", "mode"} <= names  # what the hover tooltips read


def test_trajectories_stream_matches_fresh_render(document):
    runs = [
        simulate(Chain(Muscle(), lambda_m=lam, segments=n)) for lam, n in ((1.15, 17), (0.85, 5))
    ]
    datas = [figures.trajectory_data(runs[0], 0.0), figures.trajectory_data(runs[1], 1.5)]
    _check(datas, document)


def test_chain_frames_stream_matches_fresh_render(document):
    first = simulate(Chain(Muscle(), lambda_m=1.15, segments=17))
    other = simulate(Chain(Muscle(), lambda_m=1.45, segments=9))
    datas = [
        figures.chain_frame(first, 0),
        figures.chain_frame(first, 150),
        figures.chain_frame(other, 7),
    ]
    _check(datas, document)


def test_stability_map_stream_matches_fresh_render(document):
    datas = [
        figures.map_data(stability_map(), 1.15, 0.0),
        figures.map_data(
            stability_map(Chain(Muscle(curves="degroote2016"), segments=40)), 1.3, 1e-3
        ),
    ]
    _check(datas, document)


@pytest.mark.parametrize("frame", [0, 57, 200])
def test_player_frame_matches_fresh_chain_render(document, frame):
    result = simulate(Chain(Muscle(), lambda_m=1.15, segments=17))
    view = ChainView(result)
    view.figure.pane.get_root(document)
    view.show_frame(frame)
    (live,) = view.figure.bokeh_figures()
    assert summary(live) == summary(_fresh(figures.chain_frame(result, frame)))
    assert f'data-frame="{frame}"' in view.readout.object


def test_many_updates_keep_the_glyphs(document):
    datas = [
        figures.spectrum_data(Chain(Muscle(chi_bm=chi), lambda_m=lam, segments=17))
        for lam, chi in ((1.15, 0), (0.85, 0), (1.2, 0.0005), (1.45, 0), (1.0, 0.002), (1.3, 0))
    ]
    fig = StreamedFigure(datas[0])
    fig.pane.get_root(document)
    (live,) = fig.bokeh_figures()
    renderers = list(live.renderers)
    for data in datas[1:]:
        fig.show(data)
        assert list(live.renderers) == renderers  # the same glyphs, none added or hidden
        assert summary(live) == summary(_fresh(data))


def test_a_lambda_m_move_resends_only_the_marker(document):
    base = figures.force_length_data(Muscle())
    fig = StreamedFigure(figures.with_lambda_m(base, 1.15))
    fig.pane.get_root(document)
    (live,) = fig.bokeh_figures()
    sources = {id(r.data_source): r.data_source.data for r in fig.glyph_renderers()}
    fig.show(figures.with_lambda_m(base, 0.9))
    changed = [
        r for r in fig.glyph_renderers() if r.data_source.data is not sources[id(r.data_source)]
    ]
    assert len(changed) == 2  # the marker line and its label
    (marker,) = fig.layer_sources("lambda_m")
    np.testing.assert_array_equal(marker.data["stretch"], [0.9, 0.9])
    assert summary(live) == summary(_fresh(figures.with_lambda_m(base, 0.9)))


def test_a_new_rendering_after_updates_shows_the_current_data():
    datas = [
        figures.force_length_data(Muscle(), 1.15),
        figures.force_length_data(Muscle(chi_bm=1e-3), 0.8),
    ]
    fig = StreamedFigure(datas[0])
    fig.pane.get_root(Document())
    fig.show(datas[1])
    fig.pane.get_root(Document())  # e.g. a second browser tab of the same session
    first, second = fig.bokeh_figures()
    assert summary(first) == summary(second) == summary(_fresh(datas[1]))
    fig.show(datas[0])  # and both keep following
    assert summary(first) == summary(second) == summary(_fresh(datas[0]))


def test_data_of_another_kind_is_refused(document):
    fig = StreamedFigure(figures.force_length_data(Muscle(), 1.15))
    fig.pane.get_root(document)
    other = figures.spectrum_data(Chain())
    with pytest.raises(ValueError, match="data must be a force_length PlotData"):
        fig.show(other)
    with pytest.raises(ValueError, match="layers must be among"):
        fig.data.with_layers(bogus={})
