"""muscle-core dashboard: ``panel serve app`` serves it at /app.

Thin: the page is :class:`muscle_dashboard.dashboard.Dashboard` (this directory), which
arranges views of muscle_core and holds no physics.
"""

from contextlib import nullcontext

import panel as pn
from muscle_dashboard.dashboard import Dashboard

pn.extension("katex", notifications=False, design="bootstrap")

doc = pn.state.curdoc
# Bokeh walks the document's whole model graph after every root added and every JS
# callback attached (about 18 walks of ~650 models for this page); frozen, it walks once.
with doc.models.freeze() if doc is not None else nullcontext():
    Dashboard(location=pn.state.location).template().servable(title="muscle-core")
