"""muscle-core dashboard: ``panel serve app`` serves it at /app.

Thin: the page is :class:`muscle_dashboard.dashboard.Dashboard` (this directory), which
arranges views of muscle_core and holds no physics; :mod:`muscle_dashboard.server` tunes
the server process for a class (after the first page).
"""

from contextlib import nullcontext

import panel as pn
from muscle_dashboard import bokeh_fixes, bokehjs_fixes, panel_fixes, server, urlstate
from muscle_dashboard.dashboard import Dashboard
from panel.io.resources import get_dist_path

# four of Bokeh's per-model costs, contained: a page open took 0.36 s of server CPU,
# 0.22 s with the first three (docs/upstream-bokeh-per-model-costs.md)
bokeh_fixes.install()
# a message Panel queued while writing the page's previous one waited for the next write:
# a click's whole answer (docs/upstream-panel-stranded-writes.md)
panel_fixes.install()
# apply_signatures: Panel rewrites every component class's __init__ signature (for IDEs'
# completion) at each call, 2 ms of every page on a server
pn.extension(notifications=False, design="bootstrap", apply_signatures=False)

doc = pn.state.curdoc
if doc is not None and doc.session_context is not None:
    # Panel's stylesheets from this server, never its CDN (a lab has no internet). Panel
    # 1.9.4 sets this variable, which its components read, only when it renders a page's
    # HTML; a session that Bokeh builds when the websocket connects (the page's own
    # session was discarded as unused first, as happens under simultaneous opens) kept
    # every stylesheet on cdn.holoviz.org. docs/upstream-panel-websocket-session-css.md
    doc.template_variables.setdefault("dist_url", get_dist_path(cdn=False))
location = urlstate.location_from_request(doc)
# Bokeh's property checks on the process's first page only: every page is built by the
# same code (muscle_dashboard.server)
checks = server.property_checks()
# Bokeh walks the document's whole model graph after every root added and every JS
# callback attached; frozen, it walks once.
with checks(), doc.models.freeze() if doc is not None else nullcontext():
    dash = Dashboard(location=location)
    dash.template().servable(title="muscle-core", location=location)
    if doc is not None:
        doc.js_on_event("document_ready", dash.presentation)  # its key (P), page-wide
        # every plot paint restyled each renderer: docs/upstream-bokehjs-position-stylesheets.md
        bokehjs_fixes.install(doc)
if dash.build_live is not None:
    # the live figures one per turn of the loop, then onto the page: other sessions'
    # messages are handled between the steps of this page's build (Dashboard.defer_figures)
    dash.in_turns([dash.build_figure] * dash.LIVE_FIGURES + [dash.build_live], around=checks)
server.page_built()
if doc is not None and doc.session_context is not None:
    doc.on_session_destroyed(server.session_ended)
