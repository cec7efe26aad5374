"""Contained fixes for five costs that BokehJS 3.9 pays in the browser on a plot's updates.

1. **Position stylesheets rewritten.** Every renderer of a plot (each glyph renderer,
   axis, grid, title, legend) has a small ``<style>`` of its own that places its
   element: ``RendererView.paint`` calls ``update_position``, which sets that
   stylesheet's text (``InlineStyleSheet._update``: ``el.textContent = css``) on *every*
   paint, the same text or not. A rewritten sheet marks its element's style dirty, and
   the renderer's visuals then read their CSS properties (see 2), which restyles the
   element at once. In Debian's Chromium, traced during a lambda_M drag at N = 17
   (benchmarks/browser_profile.py --case drag), that was 85 style recalculations of one
   element each, 0.5-1.5 ms apiece, some 15-23 ms of every frame of the three plots
   (frames of 63-91 ms); with same-text writes skipped, none of them (each frame's style
   time 6-8 ms). The fix skips a write whose text is the sheet's text already; a new
   text is written as before.
2. **Visuals read from CSS.** A visual property (a line's colour, width, dash, ...; a
   fill's, a hatch's, a text's) is read first from a CSS custom property of the
   renderer's element (``VisualProperties._get_css_value``: ``getComputedStyle(el)
   .getPropertyValue("--bk-line-color")`` and so on), and from the model only when that
   is empty: some ten calls per renderer per paint. No stylesheet of this page sets such
   a property (Bokeh's, Panel's and the app's; tests/ui/test_ui_browser.py checks the
   page's sheets), so the fix answers "" without asking. lambda_M typed at N = 17
   (benchmarks/browser_answer.py, 12 answers, medians, without -> with): the spectrum's
   paint 10.8 -> 8.4 ms, the chain's 5.7 -> 5.2 ms, the answer's patch 10.1 -> 7.9 ms. A
   page that themes Bokeh's visuals through those CSS properties must not use it.
3. **A colour bar rebuilt for colours that did not change its scale.** A continuous
   colour mapper signals ``metrics_change`` each time it maps colours
   (``ContinuousColorMapper._v_compute``), whether its low and high moved or not. Its
   colour bar then builds a new canvas of its palette (``ColorBarView._metrics_changed``:
   createElement, getContext, getImageData, putImageData) and asks the whole plot to be
   laid out and repainted. The live chain's mapper has a fixed low and high, yet its bar
   was rebuilt 7 times in each lambda_M answer (4-9 ms of script) and once in each frame
   of the animation. The fix rebuilds a bar only when what it draws from changed: the
   mapper's metrics (low, high, binning), its palette, the bar's display_low and
   display_high.
4. **A legend rebuilt for new data.** A legend listens to every model its items reach
   (``on_transitive_change(items, recursive)``: the items' renderers, their glyphs, their
   data sources), and answers any change by building its entries anew
   (``LegendView._render_items``: a canvas and three elements per entry, laid out again).
   A new column of a curve's data is such a change: 9 rebuilds in each chi_BM answer
   (the force-length's and the spectrum's legends), 2 in each lambda_M answer. What an
   entry shows that can change without a new label or item is its ``bk-hidden`` and
   ``bk-inactive`` state and its glyph, which the legend draws at every paint; the fix
   sets those two states in place when the entries, their items and labels are the ones
   in the legend already, and rebuilds otherwise.

5. **Glyph renderers' elements moved with their data.** A glyph renderer's element (an
   empty ``<div>`` in the frame's element) is placed on its glyph's data bounding box
   (``GlyphView.bbox``, in the canvas's pixels though the element sits in the frame, so
   off by the frame's corner). New data that moves a curve moves its box: a new
   position stylesheet (fix 1 cannot skip it) and a restyle of that element, about 10 per
   chi_BM answer at N = 17, in the middle of the paint. The fix places the element on the
   frame (its parent) instead, whatever the data: the text changes only when the frame
   does. Paired (benchmarks/browser_ab.py, 12 rounds): the page's style time per chi_BM
   drag 61 -> 39 ms, per lambda_M drag 56 -> 37 ms, per typed chi_BM 10 -> 4 ms. Nothing
   on this page reads those elements' geometry (BokehJS itself uses ``GlyphView.bbox``).

All are installed in the page when its document is ready (:func:`install`), only on the
BokehJS versions they were checked on (:data:`CHECKED`, read in the browser from
``Bokeh.version``), and not at all with ``MUSCLE_DASHBOARD_BOKEH_FIXES=0`` (as
:mod:`.bokeh_fixes`). They reach BokehJS through ``Bokeh.require`` ("core/dom",
"core/visuals/visual", "models/annotations/color_bar", "models/annotations/legend",
"models/renderers/glyph_renderer"),
which is not a public API: hence the version gate. The upstream report:
docs/upstream-bokehjs-position-stylesheets.md.
"""

from __future__ import annotations

import os
from typing import Any

from bokeh.models import CustomJS

__all__ = ["CHECKED", "SAME_TEXT", "install"]

#: BokehJS versions the fixes were checked on (their InlineStyleSheet._update is one line,
#: VisualProperties._get_css_value two, ColorBarView._metrics_changed reads only the
#: metrics, the palette and display_low/high, LegendView._render_items derives only the
#: hidden and inactive states from an entry's item)
CHECKED = ("3.9.2",)

#: the page's script; ``checked``: CHECKED. Sets window.__muscle_same_css,
#: window.__muscle_no_css_visuals, window.__muscle_same_bar, window.__muscle_same_legend
#: and window.__muscle_frame_glyphs to whether the fixes are in use (the tests read
#: them); the originals are kept as VisualProperties.prototype.__muscle_css_value,
#: ColorBarView.prototype.__muscle_metrics_changed, LegendView.prototype.
#: __muscle_render_items and GlyphRendererView.prototype.__muscle_update_position.
SAME_TEXT = """
const Sheet = checked.includes(Bokeh.version) ? Bokeh.require("core/dom").InlineStyleSheet : null;
if (Sheet != null && !Sheet.prototype.__muscle_same_text) {
  const write = Sheet.prototype._update;
  Sheet.prototype._update = function (css) {
    if (this.el.textContent !== css) write.call(this, css);
  };
  Sheet.prototype.__muscle_same_text = true;
}
window.__muscle_same_css = Sheet != null;
const Visual = checked.includes(Bokeh.version)
  ? Bokeh.require("core/visuals/visual").VisualProperties : null;
if (Visual != null && !Visual.prototype.__muscle_css_value) {
  Visual.prototype.__muscle_css_value = Visual.prototype._get_css_value;
  Visual.prototype._get_css_value = function (_name) { return ""; };
}
window.__muscle_no_css_visuals = Visual != null;
const Bar = checked.includes(Bokeh.version)
  ? Bokeh.require("models/annotations/color_bar").ColorBarView : null;
if (Bar != null && !Bar.prototype.__muscle_metrics_changed) {
  Bar.prototype.__muscle_metrics_changed = Bar.prototype._metrics_changed;
  Bar.prototype._metrics_changed = function () {
    const {metrics, palette} = this.color_mapper;
    if (metrics == null) return this.__muscle_metrics_changed();  // not a continuous mapper
    const {display_low, display_high} = this.model;
    const key = [metrics.min, metrics.max, metrics.binning == null ? null
                 : Array.from(metrics.binning).join(), display_low, display_high];
    const last = this.__muscle_bar_key;
    if (last != null && palette === this.__muscle_bar_palette
        && key.every((v, i) => Object.is(v, last[i]))) return;
    this.__muscle_bar_key = key;
    this.__muscle_bar_palette = palette;
    this.__muscle_metrics_changed();
  };
}
window.__muscle_same_bar = Bar != null;
const Legend = checked.includes(Bokeh.version)
  ? Bokeh.require("models/annotations/legend").LegendView : null;
if (Legend != null && !Legend.prototype.__muscle_render_items) {
  const hidden = Bokeh.require("styles/legend.css").hidden;
  Legend.prototype.__muscle_render_items = Legend.prototype._render_items;
  Legend.prototype._render_items = function () {
    const entries = this.entries;
    const built = entries != null && entries.length > 0 && !this._should_rerender_items
      && entries.every((e) => e.el.parentNode === this.grid_el);
    if (!built) return this.__muscle_render_items();
    for (const entry of entries) {
      entry.el.classList.toggle(hidden, !entry.item.visible);
      this._toggle_inactive(entry);
    }
  };
}
window.__muscle_same_legend = Legend != null;
const Glyphs = checked.includes(Bokeh.version)
  ? Bokeh.require("models/renderers/glyph_renderer").GlyphRendererView : null;
if (Glyphs != null && !Glyphs.prototype.__muscle_update_position) {
  Glyphs.prototype.__muscle_update_position = Glyphs.prototype.update_position;
  Glyphs.prototype.update_position = function () {
    const {bbox} = this.plot_view.frame;
    if (this.panel != null || bbox == null || !bbox.is_valid) {
      return this.__muscle_update_position();
    }
    // the element sits in the frame's own element: on it, whatever the data
    const {width, height} = bbox;
    this.position.replace(
      `:host { position: absolute; left: 0px; top: 0px; width: ${width}px; height: ${height}px; }`);
  };
}
window.__muscle_frame_glyphs = Glyphs != null;
"""


def install(doc: Any) -> bool:
    """Install the fix in ``doc``'s page when it is ready; returns whether it was added
    (False with MUSCLE_DASHBOARD_BOKEH_FIXES=0; the version gate is the browser's)."""
    if os.environ.get("MUSCLE_DASHBOARD_BOKEH_FIXES", "1").strip() == "0":
        return False
    doc.js_on_event("document_ready", CustomJS(args={"checked": list(CHECKED)}, code=SAME_TEXT))
    return True
