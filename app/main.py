"""muscle-core dashboard: ``panel serve app`` serves it at /app.

Thin: the page is :class:`muscle_dashboard.dashboard.Dashboard` (this directory), which
arranges views of muscle_core and holds no physics.
"""

import panel as pn
from muscle_dashboard.dashboard import Dashboard

pn.extension("katex", notifications=False, design="bootstrap")

Dashboard(location=pn.state.location).template().servable(title="muscle-core")
