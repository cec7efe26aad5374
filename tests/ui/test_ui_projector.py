"""The projector view (issue 8, items 4 and 7) in a real browser at a projector's and a
laptop's size: what a class must see is on screen without scrolling, readable, in
reading order; presentation mode; the split in slow motion."""

from __future__ import annotations

import re
import time

import pytest

pytestmark = pytest.mark.browser

PROJECTOR = {"width": 1920, "height": 1080}
LAPTOP = {"width": 1366, "height": 768}

#: what must be on screen: the four sliders, the three views and the player's button
NAMED = {
    "lambda_M slider": ".slider-lambda_m",
    "chi_BM slider": ".slider-chi_bm",
    "N slider": ".slider-segments",
    "kappa/sigma0 slider": ".slider-kappa_ratio",
    "force-length curve": ".view-force_length",
    "chain": ".view-chain",
    "play button": ".player-play",
    "spectrum": ".view-spectrum",
}

# Font sizes (px) of every plot's axis labels, tick labels and legends (Bokeh's models).
PLOT_TEXT = """() => {
  const px = (s) => { const m = /([0-9.]+)(px|pt)/.exec(String(s?.value ?? s));
                      return m ? (m[2] === 'pt' ? 4 / 3 : 1) * parseFloat(m[1]) : null; };
  const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && m.type === 'Plot' && v.el.getBoundingClientRect().width > 0) {
      for (const a of [...m.below, ...m.left, ...m.right]) {
        if (a.axis_label) out.push(['axis label', px(a.axis_label_text_font_size)]);
        if (a.major_label_text_font_size)
          out.push(['ticks', px(a.major_label_text_font_size)]);
        if (a.label_text_font_size) out.push(['legend', px(a.label_text_font_size)]);
      }
      for (const c of m.center)
        if (c.label_text_font_size) out.push(['legend', px(c.label_text_font_size)]);
    }
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""

# The width of every line glyph of the force-length plot (px).
LINE_WIDTHS = """() => {
  const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && m.type === 'Plot' && (m.css_classes ?? []).includes('view-force_length'))
      for (const r of m.renderers)
        if (r.glyph && r.glyph.type === 'Line')
          out.push(r.glyph.line_width?.value ?? r.glyph.line_width);
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""

# The views' headings on screen (a heading Div, or a Div that starts with one): text,
# left, top.
#: the right edge of the status's table (px), through the shadow roots
STATUS_RIGHT = """() => {
  const find = (root) => {
    for (const el of root.querySelectorAll("*")) {
      if (el.tagName === "TABLE" && el.classList.contains("status-table")) return el;
      if (el.shadowRoot) { const t = find(el.shadowRoot); if (t) return t; }
    }
    return null;
  };
  const t = find(document);
  return t ? t.getBoundingClientRect().right : null;
}"""
#: every text note of the plots on screen: its text, how far (px) its drawn extent stays
#: inside the plot's frame on the left and on the right (negative: cut off), its plot's
#: id and its box [left, top, right, bottom] (px). The extent is measured with the
#: note's own font (canvas measureText) from its anchor, mapped to the screen by the
#: renderer's own scales.
NOTE_MARGINS = """() => {
  const ctx = document.createElement('canvas').getContext('2d');
  const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && m.type === 'Plot' && v.el.getBoundingClientRect().width > 0) {
      const frame = v.frame.bbox;
      for (const [r, rv] of v.renderer_views) {
        const g = r.glyph;
        if (!g || g.type !== 'Text') continue;
        const d = r.data_source.data;
        const spec = (p, i) => {
          const s = g[p];
          if (s != null && typeof s === 'object' && 'field' in s) return d[s.field][i];
          return s != null && typeof s === 'object' && 'value' in s ? s.value : s;
        };
        for (let i = 0; i < d.x.length; i++) {
          const text = String(d.text[i] ?? '');
          if (!text.trim() || !isFinite(d.x[i]) || !isFinite(d.y[i])) continue;
          const font = ['text_font_style', 'text_font_size', 'text_font'];
          ctx.font = font.map((p) => spec(p, i)).join(' ');
          const lines = text.split('\\n');
          const w = Math.max(...lines.map((l) => ctx.measureText(l).width));
          const sx = rv.coordinates.x_scale.compute(d.x[i]);
          const sy = rv.coordinates.y_scale.compute(d.y[i]);
          const align = spec('text_align', i);
          const left = align === 'right' ? sx - w : align === 'center' ? sx - w / 2 : sx;
          // the ink of the lines, hanging from y (baseline top), a line height apart
          ctx.textBaseline = 'top';
          const first = ctx.measureText(lines[0]), last = ctx.measureText(lines.at(-1));
          const px = parseFloat(ctx.font.match(/([0-9.]+)px/)[1]);
          const step = px * (spec('text_line_height', i) ?? 1.2);
          const top = sy - first.actualBoundingBoxAscent;
          const bottom = sy + step * (lines.length - 1) + last.actualBoundingBoxDescent;
          out.push([text, left - frame.left, frame.right - (left + w),
                    v.model.id, [left, top, left + w, bottom]]);
        }
      }
    }
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""
#: every plot title on screen whose longest line ends past its plot's right edge: the
#: text and by how much (px); a Bokeh title does not wrap, it is cut off
TITLE_OVERFLOW = """() => {
  const ctx = document.createElement('canvas').getContext('2d');
  const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && m.type === 'Plot' && m.title && v.el.getBoundingClientRect().width > 0) {
      const t = m.title;
      ctx.font = `${t.text_font_style} ${t.text_font_size} ${t.text_font}`;
      const w = Math.max(...String(t.text).split('\\n').map((l) => ctx.measureText(l).width));
      const over = v.frame.bbox.left + w - v.el.getBoundingClientRect().width;
      if (over > 0) out.push([String(t.text), over]);
    }
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""
#: every plot title on screen that needs more height than its plot keeps above the frame
#: (its lines at the title's font size): the text, the height needed and the room (px)
TITLE_CLIPPED = """() => {
  const px = (s) => (String(s).endsWith('pt') ? parseFloat(s) * 4 / 3 : parseFloat(s));
  const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && m.type === 'Plot' && m.title && v.el.getBoundingClientRect().width > 0) {
      const need = String(m.title.text).split('\\n').length * px(m.title.text_font_size);
      if (need > v.frame.bbox.top) out.push([String(m.title.text), need, v.frame.bbox.top]);
    }
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""
#: every legend on screen that starts left of its plot or ends right of it: its labels
#: and by how much (px)
LEGEND_OUTSIDE = """() => {
  const out = [];
  const walk = (v) => {
    const m = v.model;
    const box = m && m.type === 'Plot' ? v.el.getBoundingClientRect() : null;
    if (box && box.width > 0) {
      for (const r of v.renderer_views.values()) {
        if (r.model.type !== 'Legend' || !r.is_displayed) continue;
        const b = r.el.getBoundingClientRect();
        if (b.width === 0) continue;
        const left = box.left - b.left, right = b.right - box.right;
        if (left > 0.5 || right > 0.5)
          out.push([r.entries.map((e) => e.label).join(', '), left, right]);
      }
    }
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""
#: the titles of the plots on screen
PLOT_TITLES = """() => {
  const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && m.type === 'Plot' && m.title && v.el.getBoundingClientRect().width > 0)
      out.push(String(m.title.text));
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""
#: the frame width (px) of the plot whose title starts "Titin"
TITIN_FRAME_WIDTH = """() => {
  let out = null;
  const walk = (v) => {
    const m = v.model;
    if (m && m.type === 'Plot' && String(m.title?.text ?? '').startsWith('Titin'))
      out = v.frame.bbox.width;
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""
#: the sidebar's buttons that reach past its right edge (px), through the shadow roots
SIDEBAR_OVERFLOW = """() => {
  const side = document.querySelector('#sidebar').getBoundingClientRect();
  const out = [];
  const dig = (root) => {
    for (const el of root.querySelectorAll('*')) {
      if (el.shadowRoot) dig(el.shadowRoot);
      const r = el.tagName === 'BUTTON' ? el.getBoundingClientRect() : null;
      if (r && r.width > 0 && r.left >= side.left && r.left < side.right && r.right > side.right)
        out.push([el.textContent.trim(), r.right - side.right]);
    }
  };
  dig(document);
  return out;
}"""
HEADINGS = """() => {
  const out = [];
  const walk = (v) => {
    const m = v.model;
    // a Bokeh Div, or Panel's HTML model (the status: its text is HTML-escaped)
    const titled = (m) => (m.css_classes ?? []).includes('view-title') ||
                          String(m.text).includes('class="view-title"') ||
                          String(m.text).includes('class=&quot;view-title&quot;');
    if (m && (m.type === 'Div' || String(m.type).endsWith('.HTML')) && titled(m)) {
      const r = v.el.getBoundingClientRect();
      if (r.width > 0) out.push([String(m.text).replace(/<[^>]*>/g, ' '), r.left, r.top]);
    }
    for (const c of (v.child_views ?? [])) walk(c);
  };
  for (const r of Object.values(Bokeh.index)) walk(r);
  return out;
}"""


def open_at(browser, url: str, viewport: dict[str, int]):
    context = browser.new_context(viewport=viewport)
    page = context.new_page()
    page.set_default_timeout(120_000)
    page.console_errors = []  # type: ignore[attr-defined]
    page.on("console", lambda m: m.type == "error" and page.console_errors.append(m.text))
    page.on("pageerror", lambda e: page.console_errors.append(str(e)))
    page.goto(url)
    page.wait_for_selector('.status[data-verdict="splits"]')
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
    page.wait_for_timeout(1000)  # the layout settles (the plots size to the stage)
    return context, page


def boxes(page) -> dict[str, dict[str, float] | None]:
    return {name: page.locator(sel).first.bounding_box() for name, sel in NAMED.items()}


def outside(found: dict[str, dict[str, float] | None], viewport: dict[str, int]) -> list[str]:
    """The named elements not wholly inside the viewport (or not shown at all)."""
    bad = []
    for name, b in found.items():
        if b is None or b["width"] < 10 or b["height"] < 10:
            bad.append(f"{name}: not shown ({b})")
        elif (
            b["x"] < 0
            or b["y"] < 0
            or b["x"] + b["width"] > viewport["width"] + 0.5
            or b["y"] + b["height"] > viewport["height"] + 0.5
        ):
            bad.append(f"{name}: {b} outside {viewport}")
    return bad


def overlapping(notes: list[list]) -> list[tuple[str, str]]:
    """Pairs of notes (of NOTE_MARGINS) of one plot whose boxes overlap."""
    pairs = []
    for i, (a, *_, plot_a, box_a) in enumerate(notes):
        for b, *_, plot_b, box_b in notes[i + 1 :]:
            if plot_a == plot_b and not (
                box_a[2] <= box_b[0]
                or box_b[2] <= box_a[0]
                or box_a[3] <= box_b[1]
                or box_b[3] <= box_a[1]
            ):
                pairs.append((a, b))
    return pairs


def reading_order(headings: list[list]) -> list[str]:
    """The headings' letters, read left to right along each line, lines top to bottom
    (headings whose tops are within 40 px share a line)."""
    rows: list[list[list]] = []
    for h in sorted(headings, key=lambda h: h[2]):
        if rows and abs(rows[-1][0][2] - h[2]) < 40:
            rows[-1].append(h)
        else:
            rows.append([h])
    letters = []
    for row in rows:
        for text, _left, _top in sorted(row, key=lambda h: h[1]):
            letters.append(re.search(r"\(([a-f])\)", text).group(1))
    return letters


@pytest.mark.parametrize("viewport", [PROJECTOR, LAPTOP], ids=["1920x1080", "1366x768"])
def test_the_named_views_are_all_inside_the_viewport(browser, server, viewport):
    context, page = open_at(browser, server, viewport)
    try:
        assert outside(boxes(page), viewport) == []
        # without scrolling: the page itself did not need to move
        assert page.evaluate("() => [window.scrollX, window.scrollY]") == [0, 0]
        # the views share the window: none is a sliver
        for name in ("force-length curve", "chain", "spectrum"):
            b = boxes(page)[name]
            assert b["height"] >= 150 and b["width"] >= 300, (name, b)
        # text readable from the back of the room: plots' text and the controls >= 16 px
        sizes = page.evaluate(PLOT_TEXT)
        assert len(sizes) >= 6 and all(px is not None and px >= 16 for _, px in sizes), sizes
        label = page.locator(".ctl-lambda_m label").first
        assert float(label.evaluate("(el) => parseFloat(getComputedStyle(el).fontSize)")) >= 16
        # the status's text wraps in its column, not past the window's edge (at 1366 px
        # its table was 520 px wide in a 369-px column and the rows were cut off)
        right = page.evaluate(STATUS_RIGHT)
        assert right is not None and right <= viewport["width"], right
        # thicker lines than the paper figures' 2 px total curve
        assert max(page.evaluate(LINE_WIDTHS)) >= 3
        # letters in reading order: (a)-(d) on the first tab, (e) and (f) on the next
        assert reading_order(page.evaluate(HEADINGS)) == ["a", "b", "c", "d"]
        page.get_by_text("Stability map and trajectories").first.click()
        page.wait_for_function(f"() => ({HEADINGS})().some((h) => h[0].includes('(f)'))")
        page.wait_for_timeout(500)
        assert reading_order(page.evaluate(HEADINGS)) == ["e", "f"]
        assert page.console_errors == []
    finally:
        context.close()


LEGEND_SHOWN = """() => {
  const legend = Bokeh.documents[0].get_model_by_name("spectrum-legend");
  return legend == null ? null : legend.visible;
}"""


def test_the_spectrums_legend_is_shown_only_where_it_leaves_the_points_visible(browser, server):
    # at 1366 x 768 the spectrum's frame is some 115 px tall and its legend covered the
    # eigenvalues on the real axis; the explanation under the stage names the colours
    context, page = open_at(browser, server, PROJECTOR)
    try:
        assert page.evaluate(LEGEND_SHOWN) is True
        page.set_viewport_size(LAPTOP)
        page.wait_for_function(f"() => ({LEGEND_SHOWN})() === false")
        page.set_viewport_size(PROJECTOR)
        page.wait_for_function(f"() => ({LEGEND_SHOWN})() === true")
    finally:
        context.close()
    context, page = open_at(browser, server, LAPTOP)  # a page opened in a short window
    try:
        assert page.evaluate(LEGEND_SHOWN) is False
        assert page.console_errors == []
    finally:
        context.close()


@pytest.mark.parametrize("viewport", [PROJECTOR, LAPTOP], ids=["1920x1080", "1366x768"])
def test_presentation_mode_hides_the_sidebar_and_enlarges_the_views(browser, server, viewport):
    context, page = open_at(browser, server, viewport)
    try:
        before = boxes(page)
        page.keyboard.press("p")
        page.wait_for_function("() => document.body.classList.contains('presenting')")
        page.wait_for_timeout(1000)
        assert not page.locator("#sidebar").is_visible()
        assert not page.locator(".status-panel").first.is_visible()
        after = boxes(page)
        views = ("force-length curve", "chain", "spectrum")
        assert outside({k: after[k] for k in (*views, "play button")}, viewport) == []
        for name in views:
            area = lambda b: b["width"] * b["height"]  # noqa: E731
            assert area(after[name]) > 1.15 * area(before[name]), (name, before, after)
        # typing into a box is not a key press for the page
        page.keyboard.press("Escape")
        page.wait_for_function("() => !document.body.classList.contains('presenting')")
        assert page.locator("#sidebar").is_visible()
        box = page.locator(".ctl-segments input.bk-input").first
        box.click()
        box.press("p")
        page.wait_for_timeout(300)
        assert page.evaluate("() => document.body.classList.contains('presenting')") is False
        # the button does the same as the key
        page.locator(".present .bk-btn").first.click()
        page.wait_for_function("() => document.body.classList.contains('presenting')")
        page.get_by_text("Leave presentation (Esc)").wait_for()
        page.locator(".present .bk-btn").first.click()
        page.wait_for_function("() => !document.body.classList.contains('presenting')")
        assert page.console_errors == []
    finally:
        context.close()


def _readout(page) -> tuple[int, float]:
    el = page.locator(".time-readout [data-frame]").first
    frame = int(el.get_attribute("data-frame"))
    t = float(re.search(r"t = ([0-9.]+) s", el.inner_text()).group(1))
    return frame, t


def test_the_split_in_slow_motion(browser, server):
    context, page = open_at(browser, server, PROJECTOR)
    try:
        split = float(
            re.search(r"by t = ([0-9.]+) s", page.locator(".status").first.inner_text()).group(1)
        )
        page.locator(".player-slow .bk-btn").first.click()
        # from a little before the split, at a quarter of real time, once
        speed = page.locator(".speed select").first
        assert "slow motion" in speed.evaluate("(el) => el.selectedOptions[0].text")
        deadline = time.monotonic() + 60
        while _readout(page)[0] == 0 and time.monotonic() < deadline:
            page.wait_for_timeout(100)
        frame0, t0 = _readout(page)
        wall0 = time.monotonic()
        assert split - 1.0 <= t0 <= split, (t0, split)
        page.wait_for_timeout(4000)
        frame1, t1 = _readout(page)
        rate = (t1 - t0) / (time.monotonic() - wall0)
        assert frame1 > frame0
        assert 0.15 <= rate <= 0.35, rate  # a quarter of real time
        page.locator(".player-play .bk-btn").first.click()  # pause
        assert page.console_errors == []
    finally:
        context.close()


@pytest.mark.parametrize("viewport", [PROJECTOR, LAPTOP], ids=["1920x1080", "1366x768"])
def test_the_players_buttons_fit_their_labels_on_one_row_while_playing(browser, server, viewport):
    # "❚❚ Pause" ran under the next button (its 80-px box, a new user's trial at 1366)
    context, page = open_at(browser, server, viewport)
    try:
        play = page.locator(".player-play .bk-btn").first
        play.click()
        page.wait_for_function(
            "(el) => el.textContent.includes('Pause')", arg=play.element_handle()
        )
        sels = (".player-play .bk-btn", ".player-slow .bk-btn", ".player-loop", ".speed select")
        found = [page.locator(sel).first.bounding_box() for sel in sels]
        # on one row (the player keeps its height), each control clear of the next; a
        # label wider than its button widens the button past its box, over the next one
        assert max(b["y"] for b in found) - min(b["y"] for b in found) < 10, found
        for k in range(len(sels) - 1):
            a, b = found[k], found[k + 1]
            assert a["x"] + a["width"] <= b["x"] + 0.5, (sels[k], a, b)
        label = page.locator(".player-play .bk-btn").first
        assert label.evaluate("(el) => el.scrollWidth <= el.clientWidth")
        play.click()  # pause
        assert page.console_errors == []
    finally:
        context.close()


def test_the_slow_motion_button_is_greyed_out_and_inert_for_a_run_that_does_not_split(
    browser, server
):
    context = browser.new_context(viewport=PROJECTOR)
    page = context.new_page()
    page.set_default_timeout(120_000)
    try:
        page.goto(server + "?lambda_m=0.85")  # off the dip: the run does not split
        page.wait_for_selector('.status[data-verdict="stable"]')
        button = page.locator(".player-slow .bk-btn").first
        opacity = "(el) => Number(getComputedStyle(el).opacity)"
        assert button.evaluate(opacity) < 0.7
        # ... and announced as disabled (it stays focusable: a click does nothing)
        aria = "(el) => el.getAttribute('aria-disabled')"
        page.wait_for_function(f"(el) => ({aria})(el) === 'true'", arg=button.element_handle())
        button.click(force=True)
        page.wait_for_timeout(1000)
        speed = page.locator(".speed select").first
        assert "real time" in speed.evaluate("(el) => el.selectedOptions[0].text")
        assert _readout(page)[0] == 0  # nothing plays
        box = page.locator(".ctl-lambda_m input.bk-input").first
        box.fill("1.15")
        box.press("Enter")
        page.wait_for_selector('.status[data-verdict="splits"]')
        page.wait_for_function(f"(el) => ({opacity})(el) === 1", arg=button.element_handle())
        page.wait_for_function(f"(el) => ({aria})(el) === 'false'", arg=button.element_handle())
    finally:
        context.close()


@pytest.mark.parametrize("viewport", [PROJECTOR, LAPTOP], ids=["1920x1080", "1366x768"])
def test_the_plots_notes_and_the_sidebars_buttons_are_not_cut_off(browser, server, viewport):
    # at 1366 x 768 the force-length's "unremovable dip" note began 7 px left of its
    # frame, the spectrum's "unstable" note ended 1.5 px past it, the lambda_M note of
    # lambda_M = 1.75 was wholly outside the frame (at either size), and two of the
    # paper's cases' buttons reached 1.7 px past the sidebar; for lambda_M < 1 the
    # lambda_M note crossed the unremovable dip's note
    context, page = open_at(browser, server, viewport)
    try:
        for lam in ("1.15", "1.75", "1.31", "0.9", "0.45"):
            if lam != "1.15":
                box = page.locator(".ctl-lambda_m input.bk-input").first
                box.fill(lam)
                box.press("Enter")
                page.wait_for_function(
                    f"() => ({NOTE_MARGINS})().some((n) => n[0].includes('{lam}'))"
                )
            found = page.evaluate(NOTE_MARGINS)
            texts = " | ".join(n[0] for n in found)
            assert "unremovable" in texts and "unstable" in texts and lam in texts, texts
            assert [n for n in found if min(n[1], n[2]) < 0] == [], (lam, found)
            assert overlapping(found) == [], lam
        assert page.evaluate(SIDEBAR_OVERFLOW) == []
        assert page.console_errors == []
    finally:
        context.close()


def test_no_plot_title_is_cut_off_at_1366(browser, server):
    # three of the protocol tab's titles ran past their plots at 1366 x 768 (by up to
    # 220 px: the titin map's); a title is left-aligned on its frame and does not wrap
    context, page = open_at(browser, server, LAPTOP)
    try:
        for snippet in (TITLE_OVERFLOW, TITLE_CLIPPED, LEGEND_OUTSIDE):
            assert page.evaluate(snippet) == [], snippet[:60]
        page.get_by_text("Stability map and trajectories").first.click()
        page.wait_for_function(f"() => ({PLOT_TITLES})().length >= 2")  # built when opened
        page.wait_for_timeout(1000)  # the layout settles
        for snippet in (TITLE_OVERFLOW, TITLE_CLIPPED, LEGEND_OUTSIDE):
            assert page.evaluate(snippet) == [], snippet[:60]
        page.get_by_text("Protocols").first.click()
        page.wait_for_function(f"() => ({PLOT_TITLES})().some((t) => t.includes('Titin'))")
        page.wait_for_timeout(1000)  # the layout settles
        titles = page.evaluate(PLOT_TITLES)
        assert len(titles) >= 4 and any("Titin" in t for t in titles), titles
        assert page.evaluate(TITLE_OVERFLOW) == []
        # the stretches' title gained its second line after the plot was laid out (the
        # placeholder's had one): BokehJS kept one line's room and cut the first line
        assert page.evaluate(TITLE_CLIPPED) == []
        # the titin map's two-column legend, centred under a 168-px frame, began 45 px
        # left of the plot, in the next column
        assert page.evaluate(LEGEND_OUTSIDE) == []
        # the titin map's frame: 130 px when its colour bar had the live chain's 140-px
        # border; the bar sized to its labels leaves it 168 px
        frame = page.evaluate(TITIN_FRAME_WIDTH)
        assert frame is not None and frame >= 160, frame
        assert page.console_errors == []
    finally:
        context.close()
