"""A figure updated in place must show exactly what a fresh render of the new object shows.

The reference is an independent path: ``hv.render`` of the new object into a new Bokeh
figure, with none of the in-place machinery (Pipe, DynamicMap, the app's corrections).
"""

import holoviews as hv
import pytest
from figure_summary import summary
from muscle_dashboard.live import LiveFigure, install
from muscle_dashboard.views import ChainView

from muscle_core import Chain, Muscle, figures, simulate

install()


def _live_after(objs, document):
    fig = LiveFigure(objs[0])
    fig.pane.get_root(document)
    for obj in objs[1:]:
        fig.show(obj)
    (bokeh_fig,) = fig.bokeh_figures()
    return bokeh_fig


def _fresh(obj):
    return hv.render(obj, backend="bokeh")


def test_force_length_update_matches_fresh_render(document):
    # chi_BM = 0 has two dips (one unremovable below 1); chi = 0.002 and another family
    # change the number of shaded layers, the title, the legend and the y range.
    states = [
        (Muscle(), 1.15),
        (Muscle(chi_bm=0.002, curves="thelen2003"), 0.85),
        (Muscle(chi_bm=0.0005), 1.3),
    ]
    objs = [figures.force_length(m, lam) for m, lam in states]
    live = summary(_live_after(objs, document))
    fresh = summary(_fresh(objs[-1]))
    assert live == fresh
    # and the state really changed on the way
    assert summary(_fresh(objs[0])) != fresh


def test_spectrum_update_matches_fresh_render_with_hover_columns(document):
    objs = [
        figures.spectrum(Chain(Muscle(), lambda_m=1.15, segments=17)),
        figures.spectrum(Chain(Muscle(chi_bm=0.002), lambda_m=0.85, segments=40)),
    ]
    live = summary(_live_after(objs, document))
    assert live == summary(_fresh(objs[-1]))
    # the hover columns (Re, Im, mode) are present after the update
    names = {k for layer in live["layers"] if layer[0] == "Scatter" for k, _ in layer[1]}
    assert {"re", "im", "mode"} <= names


def test_trajectories_update_matches_fresh_render(document):
    runs = [
        simulate(Chain(Muscle(), lambda_m=lam, segments=n)) for lam, n in ((1.15, 17), (0.85, 5))
    ]
    objs = [figures.trajectories(r, 0.0) for r in runs]
    assert summary(_live_after(objs, document)) == summary(_fresh(objs[-1]))


@pytest.mark.parametrize("frame", [0, 57, 200])
def test_player_frame_patch_matches_fresh_chain_render(document, frame):
    result = simulate(Chain(Muscle(), lambda_m=1.15, segments=17))
    view = ChainView(result)
    view.figure.pane.get_root(document)
    view.show_frame(frame)
    (live,) = view.figure.bokeh_figures()
    data = figures.chain_data(result, frame)
    fresh = _fresh(figures.chain_element(data) * figures.chain_masses(data))
    assert summary(live) == summary(fresh)
    assert f'data-frame="{frame}"' in view.readout.object


def test_many_updates_reuse_the_glyphs_and_keep_the_legend_true(document):
    # the spectrum's legend labels carry the growth rates: they change every time
    objs = [
        figures.spectrum(Chain(Muscle(chi_bm=chi), lambda_m=lam, segments=17))
        for lam, chi in (
            (1.15, 0),
            (0.85, 0),
            (1.2, 0.0005),
            (1.45, 0),
            (1.0, 0.002),
            (1.3, 0),
            (0.9, 0.001),
            (1.25, 0),
        )
    ]
    fig = LiveFigure(objs[0])
    fig.pane.get_root(document)
    (live,) = fig.bokeh_figures()
    count = len(live.renderers)
    for obj in objs[1:]:
        fig.show(obj)
        assert len(live.renderers) == count  # no glyph added, none left behind hidden
        assert summary(live) == summary(_fresh(obj))


def test_force_length_slots_are_reused_when_chi_changes(document):
    objs = [figures.force_length(Muscle(chi_bm=chi), 1.15) for chi in (0, 1e-4, 2e-4, 0, 3e-4)]
    fig = LiveFigure(objs[0])
    fig.pane.get_root(document)
    (live,) = fig.bokeh_figures()
    for obj in objs[1:]:
        fig.show(obj)
        assert summary(live) == summary(_fresh(obj))
    # a new dip interval may need a new slot once; going through the same states again
    # must not add any
    count = len(live.renderers)
    for obj in objs:
        fig.show(obj)
    assert len(live.renderers) == count
