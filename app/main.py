"""muscle-core dashboard: ``panel serve app`` (served at /app).

Minimal first version: sliders from the model's param parameters and a status line.
"""

import panel as pn

from muscle_core import Chain, Muscle, report

pn.extension()

muscle = Muscle()
chain = Chain(muscle)


def _status(lambda_m: float, chi_bm: float) -> str:
    chain.lambda_m = lambda_m
    muscle.chi_bm = chi_bm
    r = report(chain)
    word = "stable" if r.stable else "splits"
    return f"## {word}\n\npredicted growth rate {r.growth_rate_predicted:.3g} 1/s"


lam = pn.widgets.FloatSlider.from_param(chain.param.lambda_m, step=0.01)
chi = pn.widgets.FloatSlider.from_param(muscle.param.chi_bm, end=0.01, step=0.0001)
status = pn.pane.Markdown(pn.bind(_status, lam, chi))

pn.template.FastListTemplate(
    title="muscle-core: dynamical stability of skeletal muscle",
    sidebar=[lam, chi],
    main=[status],
).servable()
