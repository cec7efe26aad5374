"""Control groups: widgets made from the param parameters of Muscle and Chain.

Every widget is ``Widget.from_param(model.param.x, ...)``, so its label comes from the
paper's symbol, its tooltip from the parameter's doc, and the widget and the model stay
linked both ways (a preset or the URL moves the widget). Slider ranges are the
classroom ranges; the typed box beside each slider accepts the model's whole range
(``fixed_start``/``fixed_end``), except for N and t_end where the dashboard keeps runs
interactive (:class:`~muscle_dashboard.urlstate.DashboardLimits`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import panel as pn
import param

from muscle_core.chain import Chain
from muscle_core.muscle import Muscle

from .urlstate import URL_FIELDS, DashboardLimits

__all__ = ["ModelControls", "PRESETS", "Presets"]

_W = pn.widgets


def _bounds(p: param.Parameter) -> tuple[float, float]:
    lo, hi = p.bounds or (None, None)
    assert lo is not None and hi is not None
    return float(lo), float(hi)


def _tip(p: param.Parameter) -> str:
    return (p.doc or "").strip()


class ModelControls(pn.viewable.Viewer):
    """The model's settings: muscle (curves, a, chi_BM, kappa/sigma0, nu, Lamé) and run."""

    def __init__(self, muscle: Muscle, chain: Chain, **params: Any) -> None:
        super().__init__(**params)
        self.muscle, self.chain = muscle, chain
        m, c = muscle.param, chain.param
        lam_lo, lam_hi = _bounds(c.lambda_m)
        self.lambda_m = _W.EditableFloatSlider.from_param(
            c.lambda_m,
            label="λ_M: whole-muscle stretch",
            start=0.5,
            end=1.7,
            step=0.005,
            fixed_start=lam_lo,
            fixed_end=lam_hi,
            format="0.000",
        )
        # Fine near the paper's 0.0015 (critical chi_BM is ~8e-4): the slider spans
        # [0, 0.01] in steps of 1e-5; the box takes any value in [0, 1].
        self.chi_bm = _W.EditableFloatSlider.from_param(
            m.chi_bm,
            label="χ_BM: base-material fraction",
            start=0.0,
            end=0.01,
            step=1e-5,
            fixed_start=0.0,
            fixed_end=1.0,
            format="0.00000",
        )
        seg = DashboardLimits.param.segments
        self.segments = _W.EditableIntSlider.from_param(
            c.segments,
            label="N: segments",
            start=3,
            end=seg.bounds[1],
            step=1,
            fixed_start=seg.bounds[0],
            fixed_end=seg.bounds[1],
        )
        self.kappa_ratio = _W.EditableFloatSlider.from_param(
            m.kappa_ratio,
            label="κ/σ₀: bulk modulus / max stress",
            start=0.1,
            end=100.0,
            step=0.1,
            fixed_start=1e-3,
            fixed_end=_bounds(m.kappa_ratio)[1],
            format="0.0[00]",
        )
        self.activation = _W.FloatSlider.from_param(
            m.activation,
            label="a: activation",
            start=0.0,
            end=1.0,
            step=0.01,
        )
        self.curves = _W.Select.from_param(
            m.curves, label="Curve family", description=_tip(m.curves)
        )
        self.lame = _W.RadioButtonGroup.from_param(
            m.lame, label="Lamé convention", color="default", description=_tip(m.lame)
        )
        self.nu = _W.FloatInput.from_param(
            m.nu,
            label="\u03bd: Poisson's ratio",
            step=0.001,
            start=-0.999,
            end=0.4999,
            description=_tip(m.nu),
        )
        self.model = _W.RadioButtonGroup.from_param(
            c.model, label="Model", color="default", description=_tip(c.model)
        )
        self.perturbation = _W.EditableFloatSlider.from_param(
            c.perturbation,
            label="Perturbation a (\u00d7 l_s)",
            start=0.001,
            end=0.05,
            step=0.001,
            fixed_start=1e-6,
            fixed_end=_bounds(c.perturbation)[1],
            format="0.000",
        )
        tend = DashboardLimits.param.t_end
        self.t_end = _W.EditableFloatSlider.from_param(
            c.t_end,
            label="t_end: muscle time (s)",
            start=0.5,
            end=20.0,
            step=0.5,
            fixed_start=0.01,
            fixed_end=tend.bounds[1],
            format="0.0[0]",
        )
        self.seed = _W.IntInput.from_param(
            c.seed, label="Seed", start=0, end=2**32 - 1, description=_tip(c.seed)
        )
        self.perturb_again = _W.Button(
            label="Perturb again",
            color="primary",
            description="A new random start: the next seed.",
        )
        self.perturb_again.on_click(self._next_seed)
        for name, widget in self.widgets.items():
            # stable hooks for the browser tests and for custom CSS
            widget.css_classes = [*widget.css_classes, f"ctl-{name}"]

    def release(self) -> None:
        """Drop the JS callbacks Panel registered for these widgets (call when the page ends).

        Panel 1.9's editable sliders register a jscallback in ``panel.links.Callback.registry``,
        a WeakKeyDictionary keyed by the slider's text box, whose entry holds the slider,
        which (through its watchers) holds the text box again: the key never dies, and
        with it the widgets, the model they are linked to and so the whole dashboard of an
        ended session (about 6 MB each, benchmarks/results/load_churn*.json).
        """
        from panel.links import Callback, Link

        for widget in self.widgets.values():
            for part in widget.select():
                Callback.registry.pop(part, None)
                Link.registry.pop(part, None)

    def _next_seed(self, _event: Any = None) -> None:
        self.chain.seed = (self.chain.seed + 1) % 2**32

    @property
    def widgets(self) -> dict[str, Any]:
        """The model widgets by parameter name: one for every URL field."""
        return {n: getattr(self, n) for n in URL_FIELDS}

    def __panel__(self) -> pn.viewable.Viewable:
        muscle = pn.Column(
            self.lambda_m,
            self.chi_bm,
            self.kappa_ratio,
            self.activation,
            self.curves,
            pn.pane.Markdown("Lamé convention", margin=(0, 10, -8, 10)),
            self.lame,
            self.nu,
            sizing_mode="stretch_width",
        )
        run = pn.Column(
            self.segments,
            pn.pane.Markdown("Model", margin=(0, 10, -8, 10)),
            self.model,
            self.perturbation,
            self.t_end,
            self.seed,
            self.perturb_again,
            sizing_mode="stretch_width",
        )
        return pn.Column(
            pn.Card(muscle, title="Muscle", collapsible=True, sizing_mode="stretch_width"),
            pn.Card(run, title="Chain and run", collapsible=True, sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )


#: name -> (settings, paper figure to show). Settings not named keep their defaults.
PRESETS: dict[str, tuple[dict[str, Any], str | None]] = {
    "Fig. 3: λ_M = 0.85": ({"lambda_m": 0.85, "chi_bm": 0.0}, "Fig. 3"),
    "Fig. 3: λ_M = 1.15": ({"lambda_m": 1.15, "chi_bm": 0.0}, "Fig. 3"),
    "Fig. 3: λ_M = 1.45": ({"lambda_m": 1.45, "chi_bm": 0.0}, "Fig. 3"),
    "Fig. 6: stabilised (χ_BM = 0.0015)": ({"lambda_m": 1.15, "chi_bm": 0.0015}, "Fig. 6"),
    "Fig. 7: χ_BM sweep at λ_M = 1.15": ({"lambda_m": 1.15, "chi_bm": 0.0}, "Fig. 7"),
}


class Presets(pn.viewable.Viewer):
    """One button per paper case; ``apply(settings, figure)`` is the dashboard's."""

    def __init__(self, apply: Callable[[dict[str, Any], str | None], None], **params: Any):
        super().__init__(**params)
        self._apply = apply
        self.buttons = []
        for label, (settings, fig) in PRESETS.items():
            b = _W.Button(label=label, color="light", sizing_mode="stretch_width")
            b.on_click(partial(self._clicked, settings, fig))
            self.buttons.append(b)

    def _clicked(self, settings: dict[str, Any], figure: str | None, _event: Any) -> None:
        self._apply(dict(settings), figure)

    def __panel__(self) -> pn.viewable.Viewable:
        return pn.Card(
            *self.buttons,
            title="The paper's cases",
            collapsible=True,
            sizing_mode="stretch_width",
        )
