"""The dashboard in a real browser against a real server (``panel serve app``)."""

from __future__ import annotations

import json
import re

import pytest
from playwright.sync_api import expect

pytestmark = pytest.mark.browser

# Every Bokeh model of the page, and a column of a data source (Bokeh 3 keeps data in a
# Map); the snippets below start with these.
_MODELS = """
  const models = [];
  for (const doc of Bokeh.documents)
    models.push(...(doc._all_models ? doc._all_models.values() : doc.all_models));
  const col = (m, k) => {
    const d = m.data;
    return d ? (d instanceof Map ? d.get(k) : d[k]) : undefined;
  };
"""

# Every view of every root, walked (all); the snippets below that need views start with it.
_VIEWS = """
  const all = [], seen = new Set();
  const walk = (v) => {
    if (!v || seen.has(v)) return;
    seen.add(v); all.push(v);
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
"""

# Largest real part of each data source that has a 're' column (the spectrum's points).
MAX_RE = (
    "() => {"
    + _MODELS
    + """
  const out = [];
  for (const m of models) {
    const re = col(m, 're');
    if (re && re.length) out.push(Math.max(...Array.from(re)));
  }
  return out.length ? Math.max(...out) : null;
}"""
)

# Every figure title: plots' own titles and the views' headings, which carry theirs.
TITLES = (
    "() => {"
    + _MODELS
    + """
  const name = (m) => m.type || m.constructor.name;
  return models.filter((m) => name(m) === 'Title' ||
                              (name(m) === 'Div' && String(m.text).includes('figure-title')))
               .map((m) => m.text);
}"""
)


# Page coordinates of the data point (x, y) in the plot that has a tap tool (the map).
PLOT_POINT = (
    "([x, y]) => {"
    + _VIEWS
    + """
  const kind = (t) => t.type || t.constructor.name;
  const taps = (m) => (m.toolbar?.tools ?? []).some((t) => kind(t) === 'TapTool');
  const v = all.find((v) => v.model && v.frame && taps(v.model));
  if (!v) return null;
  const box = (v.canvas_view ? v.canvas_view.el : v.el).getBoundingClientRect();
  return {x: box.left + v.frame.x_scale.compute(x), y: box.top + v.frame.y_scale.compute(y)};
}"""
)

# The (lambda_m, chi_bm) columns of every one-row data source (the map's current marker).
MARKERS = (
    "() => {"
    + _MODELS
    + """
  const out = [];
  for (const m of models) {
    const x = col(m, 'lambda_m'), y = col(m, 'chi_bm');
    if (x && y && x.length === 1) out.push([x[0], y[0]]);
  }
  return out;
}"""
)


def open_page(page, url):
    page.goto(url)
    page.wait_for_selector(".status[data-verdict]")
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")


def verdict(page):
    return page.locator(".status").first.get_attribute("data-verdict")


def wait_verdict(page, word):
    try:
        page.wait_for_selector(f'.status[data-verdict="{word}"]')
    except Exception as exc:  # say what the page showed instead
        status = page.locator(".status").first
        shown = status.get_attribute("data-verdict"), status.inner_text()[:300]
        msgs = page.locator(".messages").all_inner_texts()
        raise AssertionError(f"no {word!r} verdict; status {shown}, messages {msgs}") from exc


def more_settings(page):
    """Open the sidebar's "More settings" (built when first opened)."""
    page.locator(".ctl-more button").first.click()
    page.locator(".ctl-curves select").first.wait_for(state="visible")


def type_into(page, control, value):
    box = page.locator(f".ctl-{control} input.bk-input").first
    box.fill(str(value))
    box.press("Enter")


def test_page_loads_without_console_errors(page, server):
    open_page(page, server)
    page.wait_for_timeout(1500)  # let late resources and callbacks finish
    assert page.console_errors == []
    assert verdict(page) == "splits"  # the default lambda_M = 1.15 lies on the dip
    assert page.locator("text=Force-length").count() >= 1


def test_lambda_m_from_085_to_115_splits_and_changes_the_spectrum(page, server):
    open_page(page, server + "?lambda_m=0.85")
    wait_verdict(page, "stable")
    before = page.evaluate(MAX_RE)
    # no eigenvalue in the unstable half-plane (the undamped ones sit on Re = 0)
    assert before <= 0
    type_into(page, "lambda_m", 1.15)
    wait_verdict(page, "splits")
    page.wait_for_function(f"() => ({MAX_RE})() > 0")
    after = page.evaluate(MAX_RE)
    assert after > 0 and after != before
    assert "λ_M = 1.15" in " ".join(page.evaluate(TITLES))
    assert page.console_errors == []


def test_player_advances_frames(page, server):
    open_page(page, server)
    frame = page.locator(".time-readout [data-frame]").first
    assert frame.get_attribute("data-frame") == "0"
    page.locator(".player-play button").first.click()
    page.wait_for_function(
        """() => { const q = (n) => { const s = [n]; while (s.length) { const x = s.pop();
            if (x.querySelector) { const f = x.querySelector('[data-frame]'); if (f) return f; }
            for (const c of (x.children || [])) s.push(c); if (x.shadowRoot) s.push(x.shadowRoot); }
            return null; };
          const f = q(document.body); return f && Number(f.dataset.frame) >= 5; }""",
        timeout=60_000,
    )
    page.locator(".player-play button").first.click()  # pause
    page.wait_for_timeout(1000)
    stopped = int(frame.get_attribute("data-frame"))
    page.wait_for_timeout(1500)
    assert int(frame.get_attribute("data-frame")) == stopped
    time_text = frame.inner_text()
    assert re.search(r"t = \d+\.\d\d s of 6 s", time_text)
    assert page.console_errors == []


def test_a_link_restores_the_settings(page, server):
    open_page(page, server + "?lambda_m=1.45&chi_bm=0.0015&segments=20&curves=degroote2016&seed=3")
    wait_verdict(page, "stable")
    assert page.locator(".ctl-lambda_m input.bk-input").first.input_value() == "1.450"
    assert page.locator(".ctl-chi_bm input.bk-input").first.input_value() == "0.00150"
    assert page.locator(".ctl-segments input.bk-input").first.input_value() == "20"
    more_settings(page)
    assert page.locator(".ctl-seed input.bk-input").first.input_value() == "3"
    assert page.locator(".ctl-curves select").first.input_value() == "degroote2016"
    titles = " ".join(page.evaluate(TITLES))
    assert "N = 20" in titles and "degroote2016" in titles
    # the URL keeps describing the view
    assert "lambda_m=1.45" in page.url and "segments=20" in page.url
    assert page.console_errors == []


def test_a_bad_url_parameter_shows_a_message_and_the_page_works(page, server):
    open_page(page, server + "?chi_bm=2&lambda_m=0.85")
    text = page.get_by_text("chi_bm must be a number in [0, 1]; got 2")
    text.wait_for(state="visible")
    assert page.locator(".messages").first.is_visible()
    wait_verdict(page, "stable")  # lambda_m=0.85 was applied, chi_bm kept its default
    assert "chi_bm=2" not in page.url
    type_into(page, "lambda_m", 1.15)
    wait_verdict(page, "splits")
    assert page.console_errors == []


def test_clicking_the_stability_map_sets_the_sliders_and_the_status(page, server):
    open_page(page, server + "?lambda_m=0.85")
    wait_verdict(page, "stable")
    page.get_by_text("Stability map and trajectories").first.click()  # built when opened
    args = [1.15, 0.0002]
    page.wait_for_function(f"() => ({PLOT_POINT})({args!r}) !== null")
    at = page.evaluate(PLOT_POINT, args)
    page.mouse.click(at["x"], at["y"])
    # on the dip, below its edge: the run splits
    page.get_by_text("Live").first.click()
    wait_verdict(page, "splits")
    box = page.locator(".ctl-lambda_m input.bk-input").first
    assert box.input_value() == "1.150"
    chi = float(page.locator(".ctl-chi_bm input.bk-input").first.input_value())
    assert chi == pytest.approx(0.0002, abs=2.5e-5)  # one pixel is ~1e-5 of chi_BM
    page.wait_for_function("() => location.search.includes('lambda_m=1.15')")
    # Tabs are dynamic: the map's models leave the page with their tab, and come back
    # (with the marker moved) when it is shown again.
    page.get_by_text("Stability map and trajectories").first.click()
    page.wait_for_function(
        f"() => ({MARKERS})().some(([x, y]) => x === 1.15 && Math.abs(y - {chi}) < 1e-12)"
    )
    assert page.console_errors == []


def test_a_query_value_of_5000_digits_is_refused_and_the_address_bar_cleaned(page, server):
    """Issue 9 item 10: Panel's own query parser fails on more than 4300 digits."""
    open_page(page, server + "?segments=" + "1" * 5000 + "&lambda_m=0.85")
    page.get_by_text("segments must be a whole number in [3, 1000]").wait_for(state="visible")
    assert page.get_by_text("got a value of 5000 characters").count() == 1
    wait_verdict(page, "stable")  # lambda_m=0.85 was applied, segments kept its default
    page.wait_for_function("() => location.search.includes('segments=17')")
    assert "1" * 50 not in page.url and "lambda_m=0.85" in page.url
    assert page.console_errors == []


def test_a_typed_value_out_of_range_gets_the_url_message(page, server):
    open_page(page, server)
    type_into(page, "segments", 5000)
    page.get_by_text("segments must be a whole number in [3, 1000]; got 5000").wait_for(
        state="visible"
    )
    box = page.locator(".ctl-segments input.bk-input").first
    page.wait_for_function("() => true", timeout=1000)  # the box goes back to the setting in use
    assert box.input_value() == "17"
    for control, typed, message, shown in (
        ("segments", -3, "segments must be a whole number in [3, 1000]; got -3", "17"),
        ("lambda_m", 2.5, "lambda_m must be a number in [0.4, 1.8]; got 2.5", "1.150"),
    ):
        type_into(page, control, typed)
        page.get_by_text(message).wait_for(state="visible")
        # the box goes back to the setting in use
        expect(page.locator(f".ctl-{control} input.bk-input").first).to_have_value(shown)
    assert verdict(page) == "splits"  # the settings in use did not change
    assert page.console_errors == []


def test_the_protocols_tab_runs_and_shows_its_measures(page, server):
    """Served, its runs go to the worker processes and come back to this page."""
    open_page(page, server)
    page.get_by_text("Protocols").first.click()  # built when first opened
    page.wait_for_selector('.protocol-measures[data-state="done"]')
    assert "enhancement" in page.locator(".protocol-measures").first.inner_text().lower()
    page.locator(".ctl-segments input.bk-input").last.fill("12")
    page.locator(".ctl-segments input.bk-input").last.press("Enter")
    expect(page.locator(".protocol-measures").first).to_contain_text("N = 12", timeout=60_000)
    assert page.console_errors == []


# Each live plot's frame, [inner width, inner height], by its view class.
FRAMES = (
    "() => {"
    + _MODELS
    + """
  const out = {};
  for (const m of models) {
    const c = (m.css_classes || []).find((c) => c.startsWith('view-'));
    if (c && m.inner_width !== undefined) out[c] = [m.inner_width, m.inner_height];
  }
  return out;
}"""
)


def test_the_plots_keep_their_frames_when_the_settings_change(page, server):
    """A frame that changes size makes BokehJS lay the page out again and paint every plot
    a second time (the spectrum's title gaining a line, the chain's colour-bar labels
    changing width, as when chi_BM went 0.001 -> 0.0002 -> 0)."""
    open_page(page, server)
    wait_verdict(page, "splits")
    page.wait_for_function(f"() => Object.keys(({FRAMES})()).length >= 3")
    first = page.evaluate(FRAMES)
    for value in (0.001, 0.0002, 0.0, 0.0012):
        type_into(page, "chi_bm", value)
        page.wait_for_function(
            f"() => location.search.includes('chi_bm={value:g}&') "
            f"|| location.search.includes('chi_bm={value}&')"
        )
        page.wait_for_timeout(300)  # a relayout follows the paint
        assert page.evaluate(FRAMES) == first, value
    assert page.console_errors == []


def test_an_answer_is_not_echoed_back_and_the_address_follows(page, server):
    """After a typed lambda_M the page sends the value only: the server told it the new
    address first, so Panel's Location finds its href unchanged (before: an href message
    per answer, 4.7 ms of server CPU each). The address bar still follows."""
    sent = []
    page.on("websocket", lambda ws: ws.on("framesent", lambda f: sent.append(f)))
    open_page(page, server)
    page.wait_for_timeout(1500)
    for value in ("1.2", "0.95"):
        sent.clear()
        type_into(page, "lambda_m", value)
        page.wait_for_function(f"() => window.location.search.includes('lambda_m={value}')")
        page.wait_for_timeout(1500)  # the browser's echo came within 0.1 s of the answer
        attrs = [
            e.get("attr")
            for f in sent
            if isinstance(f, str) and f.startswith('{"events"')
            for e in json.loads(f)["events"]
        ]
        assert attrs == ["value"], (value, attrs)
    assert page.console_errors == []


# For each plot on the page: how many times a repaint rewrote its renderers' position
# stylesheets (BokehJS's update_position), observed on the <style> elements themselves.
POSITION_WRITES = (
    "async () => {"
    + _VIEWS
    + """
  const plots = all.filter((v) => v.model && v.frame && v.canvas_view && v.is_displayed);
  const out = [];
  for (const plot of plots) {
    const sheets = plot.computed_renderer_views.map((r) => r.position?.el).filter(Boolean);
    // painted now, in this task (request_paint's throttle could land a paint anywhere):
    // first once, as a plot last painted before the fixes were installed places its
    // glyphs anew once; then observed
    plot.invalidate_painters();
    plot.repaint();
    let writes = 0, painted = 0;
    const observer = new MutationObserver((records) => { writes += records.length; });
    const what = {childList: true, characterData: true, subtree: true};
    for (const el of sheets) observer.observe(el, what);
    const paint = plot._actual_paint;
    plot._actual_paint = function (...a) { painted++; return paint.apply(this, a); };
    try {
      plot.invalidate_painters();  // every renderer paints (and places its element)
      plot.repaint();
    } finally {
      delete plot._actual_paint;
    }
    await new Promise((r) => setTimeout(r, 0));  // the observer's records
    observer.disconnect();
    out.push({sheets: sheets.length, writes, painted,
              texts: sheets.map((el) => el.textContent.includes(":host")).every(Boolean)});
  }
  return out;
}"""
)


def test_a_repaint_does_not_rewrite_the_renderers_position_stylesheets(page, server):
    # BokehJS 3.9 rewrote every renderer's position <style> at every paint, which
    # restyled each renderer's element once per paint (bokehjs_fixes)
    open_page(page, server)
    wait_verdict(page, "splits")
    plots = page.evaluate(POSITION_WRITES)
    assert len(plots) >= 3, plots
    for plot in plots:
        assert plot["sheets"] >= 5 and plot["texts"], plot
        assert plot["writes"] == 0 and plot["painted"] == 1, plot
    assert page.evaluate("() => window.__muscle_same_css") is True


def test_a_changed_position_stylesheet_is_still_written(page, server):
    open_page(page, server)
    page.wait_for_function("() => window.__muscle_same_css === true")
    # a sheet of BokehJS's own kind: the same text is skipped, a new one written
    texts = page.evaluate(
        """() => {
      const sheet = new (Bokeh.require("core/dom").InlineStyleSheet)(":host { left: 1px; }");
      const node = sheet.el.firstChild;
      sheet.replace(":host { left: 1px; }");
      const same = sheet.el.firstChild === node;
      sheet.replace(":host { left: 2px; }");
      return [same, sheet.css];
    }"""
    )
    assert texts == [True, ":host { left: 2px; }"]
    # and a narrower window still narrows the plots' renderers (their position sheets)
    before = page.evaluate(AXIS_WIDTHS)
    page.set_viewport_size({"width": 1200, "height": 900})
    page.wait_for_function(f"(w) => ({AXIS_WIDTHS})()[0] < w[0] - 50", arg=before)
    after = page.evaluate(AXIS_WIDTHS)
    assert len(after) == len(before) >= 3, (before, after)
    assert all(a < b - 50 for a, b in zip(after, before, strict=True)), (before, after)


# Every CSS rule text of the page, its shadow roots' sheets included.
SHEET_TEXTS = """() => {
  const texts = [];
  const rules = (sheet) => {
    try { for (const r of sheet.cssRules) texts.push(r.cssText); } catch (e) { /* foreign */ }
  };
  const dig = (root) => {
    for (const sheet of root.styleSheets ?? []) rules(sheet);
    for (const sheet of root.adoptedStyleSheets ?? []) rules(sheet);
    for (const el of root.querySelectorAll("*")) if (el.shadowRoot) dig(el.shadowRoot);
  };
  dig(document);
  return texts;
}"""

# Each displayed plot repainted with BokehJS's own _get_css_value (recording what it read)
# and with the fix's: the getComputedStyle calls of each paint, and the non-empty values
# that BokehJS's own read (the fix answers "" to all).
CSS_VISUALS = (
    "async () => {"
    + _VIEWS
    + """
  const Visual = Bokeh.require("core/visuals/visual").VisualProperties.prototype;
  const fixed = Visual._get_css_value, own = Visual.__muscle_css_value;
  const plots = all.filter((v) => v.model && v.frame && v.canvas_view && v.is_displayed);
  const paint = async (plot, fn) => {
    Visual._get_css_value = fn;
    let calls = 0;
    const style = window.getComputedStyle;
    window.getComputedStyle = function (...args) { calls++; return style.apply(this, args); };
    try {
      plot.request_paint();  // every renderer paints
      await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 50)));
    } finally {
      window.getComputedStyle = style;
      Visual._get_css_value = fixed;
    }
    return calls;
  };
  const out = [];
  for (const plot of plots) {
    const read = [];
    let reads = 0;
    const recorded = function (name) {
      const value = own.call(this, name);
      reads++;
      if (value !== "") read.push([name, value]);
      return value;
    };
    const own_calls = await paint(plot, recorded);
    const fixed_calls = await paint(plot, fixed);
    out.push({own_calls, fixed_calls, reads, read});
  }
  return out;
}"""
)


def test_no_stylesheet_of_the_page_sets_bokehs_visual_css_properties(page, server):
    # bokehjs_fixes answers "" for them without asking: a sheet that set one (a theme
    # of Bokeh's visuals through CSS) would be ignored
    open_page(page, server)
    wait_verdict(page, "splits")
    texts = page.evaluate(SHEET_TEXTS)
    assert len(texts) > 100, len(texts)
    visual = re.compile(r"--bk-[a-z-]*(line|fill|hatch|text)-[a-z-]+\s*:")
    assert [t for t in texts if visual.search(t)] == []
    assert page.evaluate("() => window.__muscle_no_css_visuals") is True


def test_a_repaint_reads_no_visual_from_css_and_bokehs_own_reads_found_none(page, server):
    open_page(page, server)
    wait_verdict(page, "splits")
    page.wait_for_function("() => window.__muscle_no_css_visuals === true")
    plots = page.evaluate(CSS_VISUALS)
    assert len(plots) >= 3, plots
    for plot in plots:
        # BokehJS's own asked the element's style for every visual of every renderer,
        # and every answer was empty: "" without asking draws the same
        assert plot["reads"] >= 100 and plot["read"] == [], plot
        assert plot["own_calls"] >= 100 and plot["fixed_calls"] < plot["own_calls"] / 4, plot


# For each plot, the width of its x axis's element as laid out (its position sheet gives
# it its size).
AXIS_WIDTHS = (
    "() => {"
    + _VIEWS
    + """
  return all.filter((v) => v.model && v.frame && v.canvas_view && v.is_displayed)
            .map((v) => v.computed_renderer_views.find((r) => r.model.type === "LinearAxis"))
            .map((axis) => Math.round(axis.el.getBoundingClientRect().width));
}"""
)


# Counts, from now on, the colour bars' metrics signals and the rebuilds of their image.
BAR_COUNTS = """() => {
  const Bar = Bokeh.require("models/annotations/color_bar").ColorBarView.prototype;
  const c = (window.__bar = {signals: 0, rebuilds: 0});
  if (!Bar.__counted) {
    const signal = Bar._metrics_changed, image = Bar._set_canvas_image;
    Bar._metrics_changed = function () { window.__bar.signals++; return signal.call(this); };
    Bar._set_canvas_image = function () { window.__bar.rebuilds++; return image.call(this); };
    Bar.__counted = true;
  }
  return c;
}"""


def test_the_animation_does_not_rebuild_the_chains_colour_bar(page, server):
    # its mapper signals new metrics at every frame (BokehJS maps the colours), though
    # its low and high stay: the bar was rebuilt and the plot laid out each time
    open_page(page, server)
    wait_verdict(page, "splits")
    page.wait_for_function("() => window.__muscle_same_bar === true")
    page.evaluate(BAR_COUNTS)
    play = page.locator(".player-play button").first
    play.click()
    page.wait_for_function("() => window.__bar.signals >= 5", timeout=60_000)
    counted = page.evaluate("() => [window.__bar.signals, window.__bar.rebuilds]")
    page.wait_for_function("(n) => window.__bar.signals >= n + 10", arg=counted[0], timeout=60_000)
    play.click()  # pause
    # ten frames after the first five: the same low and high, no rebuild
    assert page.evaluate("() => window.__bar.rebuilds") == counted[1], counted
    # a new low or high is drawn: the bar's scale follows the mapper
    moved = page.evaluate(
        "async () => {"
        + _MODELS
        + _VIEWS
        + """
  const bars = all.flatMap((v) => v.renderer_views ? [...v.renderer_views.values()] : []);
  const bar = bars.find((v) => v.model.type === "ColorBar");
  const mapper = bar.model.color_mapper;
  window.__bar.rebuilds = 0;
  mapper.high = mapper.high + 1;
  await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 50)));
  return [window.__bar.rebuilds, bar._major_range.end, mapper.high];
}"""
    )
    assert moved[0] == 1 and moved[1] == moved[2], moved
    assert page.console_errors == []


def test_a_dragged_slider_writes_the_address_at_its_release(page, server):
    # a new address is a pushState (and a style recalculation) on the page's busiest
    # moments: once the hand has moved the handle twice, not before it lets go, though
    # the answers follow it (a single move may be a click on the track: its answer
    # writes the address)
    open_page(page, server)
    wait_verdict(page, "splits")
    page.wait_for_timeout(1000)
    box = page.locator(".ctl-lambda_m input.bk-input").first
    knob = page.locator(".slider-lambda_m .noUi-handle").first.bounding_box()
    x, y = knob["x"] + knob["width"] / 2, knob["y"] + knob["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for dx in (40, 80, 120):
        shown = box.input_value()
        page.mouse.move(x - dx, y, steps=3)
        # the answer to the new position is shown (the box shows it), the hand still down
        expect(box).not_to_have_value(shown)
        page.wait_for_timeout(500)
        if dx == 40:
            address = page.evaluate("() => location.search")
    held = box.input_value()
    assert page.evaluate("() => location.search") == address  # not followed since
    assert f"lambda_m={held}" not in address
    page.mouse.up()
    value = float(held)
    page.wait_for_function(
        "(v) => new URLSearchParams(location.search).get('lambda_m') !== null && "
        "Math.abs(Number(new URLSearchParams(location.search).get('lambda_m')) - v) < 1e-9",
        arg=value,
    )
    assert page.console_errors == []


def _address_has(page, name, value):
    page.wait_for_function(
        "([n, v]) => Math.abs(Number(new URLSearchParams(location.search).get(n)) - v) < 1e-9",
        arg=[name, value],
    )


def test_a_release_where_the_last_one_was_still_ends_the_drag(page, server):
    # BokehJS sends value_throttled only when it changes: a second drag released at the
    # slider's end, as the first was, sends no release. The drag then ends when the hand
    # rests, and the address follows (it stayed at the typed value between, and a value
    # typed after was not written either)
    open_page(page, server)
    wait_verdict(page, "splits")
    page.wait_for_timeout(1000)
    base = page.locator(".slider-lambda_m .noUi-base").first.bounding_box()

    def drag_to_the_end():
        knob = page.locator(".slider-lambda_m .noUi-handle").first.bounding_box()
        x, y = knob["x"] + knob["width"] / 2, knob["y"] + knob["height"] / 2
        page.mouse.move(x, y)
        page.mouse.down()
        page.mouse.move(base["x"] + base["width"] + 40, y, steps=8)
        page.mouse.up()

    drag_to_the_end()
    _address_has(page, "lambda_m", 1.7)
    type_into(page, "lambda_m", 1.2)
    _address_has(page, "lambda_m", 1.2)
    drag_to_the_end()
    _address_has(page, "lambda_m", 1.7)
    type_into(page, "lambda_m", 1.25)
    _address_has(page, "lambda_m", 1.25)
    assert page.console_errors == []


# The legends' views of the displayed plots, by plot title (first 12 characters).
_LEGENDS = (
    _VIEWS
    + """
  const legends = {};
  for (const v of all) {
    if (!(v.model && v.frame && v.renderer_views && v.is_displayed)) continue;
    for (const r of v.renderer_views.values())
      if (r.model.type === "Legend" && r.entries)
        legends[String(v.model.title?.text ?? v.model.id).slice(0, 12)] = r;
  }
"""
)


def test_an_answer_keeps_the_legends_entries_and_a_hidden_curve_stays_hidden(page, server):
    # a legend listens to its items' data sources, and BokehJS built its entries anew
    # (a canvas and three elements each) at every new column: 9 times per chi_BM answer
    open_page(page, server)
    wait_verdict(page, "splits")
    page.wait_for_function("() => window.__muscle_same_legend === true")
    marked = page.evaluate(
        "() => {"
        + _LEGENDS
        + """
  const fl = Object.entries(legends).find(([t]) => t.startsWith("Force-length"))[1];
  fl.entries[0].el.dispatchEvent(new Event("pointerdown"));  // click: hide that curve
  for (const r of Object.values(legends)) for (const e of r.entries) e.el.__kept = true;
  return {n: Object.keys(legends).length, hidden: fl.entries[0].item.renderers[0].visible};
}"""
    )
    assert marked == {"n": 2, "hidden": False}, marked
    type_into(page, "chi_bm", "0.0015")  # the paper's stabilising fraction
    wait_verdict(page, "stable")
    page.wait_for_timeout(500)
    after = page.evaluate(
        "() => {"
        + _LEGENDS
        + """
  const fl = Object.entries(legends).find(([t]) => t.startsWith("Force-length"))[1];
  const first = fl.entries[0];
  return {kept: Object.values(legends).every((r) => r.entries.every((e) => e.el.__kept)),
          visible: first.item.renderers[0].visible,
          inactive: first.el.classList.contains("bk-inactive"),
          others: fl.entries.slice(1).some((e) => e.el.classList.contains("bk-inactive"))};
}"""
    )
    assert after == {"kept": True, "visible": False, "inactive": True, "others": False}, after
    # a new label is a new entry: that legend is built anew, with its text
    relabelled = page.evaluate(
        "async () => {"
        + _LEGENDS
        + """
  const fl = Object.entries(legends).find(([t]) => t.startsWith("Force-length"))[1];
  fl.model.items[1].label = {value: "relabelled"};
  await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 50)));
  return [fl.entries[1].el.__kept ?? false, fl.entries[1].label_el.textContent];
}"""
    )
    assert relabelled == [False, "relabelled"], relabelled
    assert page.console_errors == []


# The glyph renderers of the displayed plots: how many times their position stylesheets
# were written since marked, and whether each element lies on its plot's frame.
_GLYPH_SHEETS = (
    _VIEWS
    + """
  const glyphs = [];
  for (const v of all) {
    if (!(v.model && v.frame && v.renderer_views && v.is_displayed)) continue;
    for (const r of v.renderer_views.values())
      if (r.model.type === "GlyphRenderer") glyphs.push([v, r]);
  }
"""
)


def test_new_data_does_not_move_the_glyph_renderers_elements(page, server):
    # BokehJS placed each glyph renderer's (empty) element on its data's bounding box:
    # every answer that moved a curve rewrote that renderer's position stylesheet and
    # restyled its element (about 10 of them per chi_BM answer)
    open_page(page, server)
    wait_verdict(page, "splits")
    page.wait_for_function("() => window.__muscle_frame_glyphs === true")
    page.evaluate(
        "async () => {"
        + _GLYPH_SHEETS
        + """
  // a plot last painted before the fixes were installed places its glyphs anew once:
  // painted now, before the observers
  for (const v of new Set(glyphs.map(([v]) => v))) {
    v.invalidate_painters();
    v.repaint();
  }
  await new Promise((r) => setTimeout(r, 0));
  window.__glyph_views = glyphs.map(([, r]) => r);
  window.__glyph_writes = 0;
  const observer = new MutationObserver((records) => { window.__glyph_writes += records.length; });
  for (const [, r] of glyphs)
    observer.observe(r.position.el, {childList: true, characterData: true, subtree: true});
  return glyphs.length;
}"""
    )
    type_into(page, "chi_bm", "0.0015")  # every force-length curve and the spectrum move
    wait_verdict(page, "stable")
    page.wait_for_timeout(500)
    placed = page.evaluate(
        "() => {"
        + _GLYPH_SHEETS
        + """
  const near = (a, b) => Math.abs(a - b) < 0.5;
  const off = glyphs.filter(([v, r]) => {
    const el = r.el.getBoundingClientRect(), canvas = v.canvas_view.el.getBoundingClientRect();
    const f = v.frame.bbox;  // in the canvas's pixels
    return !(near(el.left - canvas.left, f.left) && near(el.top - canvas.top, f.top)
             && near(el.width, f.width) && near(el.height, f.height));
  });
  // the views observed are the ones the answer painted (none rebuilt)
  const same = glyphs.length === window.__glyph_views.length
    && glyphs.every(([, r]) => window.__glyph_views.includes(r));
  return {n: glyphs.length, same, writes: window.__glyph_writes,
          off: off.map(([, r]) => r.model.id)};
}"""
    )
    assert placed["n"] >= 10 and placed["same"], placed
    assert placed["writes"] == 0 and placed["off"] == [], placed
    assert page.console_errors == []
