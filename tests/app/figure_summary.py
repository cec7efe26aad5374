"""What a Bokeh figure shows: title, axis ranges, visible layers and their data, legend."""

from __future__ import annotations

from typing import Any

import numpy as np
from bokeh.models import GlyphRenderer, Legend


def _column(value: Any) -> Any:
    arr = np.asarray(value, dtype=object)
    try:
        flat = np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in value])
    except (TypeError, ValueError):
        try:
            flat = np.asarray(value, dtype=float).ravel()
        except (TypeError, ValueError):
            return tuple(str(v) for v in arr.ravel())
    return ("len", flat.size, "sum", round(float(np.nansum(flat)), 9))


def summary(fig: Any) -> dict[str, Any]:
    layers = []
    for r in fig.renderers:
        if isinstance(r, GlyphRenderer):
            if r.visible:
                data = r.data_source.data
                layers.append(
                    (
                        type(r.glyph).__name__,
                        tuple(sorted((k, _column(v)) for k, v in data.items())),
                    )
                )
        elif getattr(r, "visible", True):
            props = tuple(
                (k, repr(getattr(r, k)))
                for k in ("location", "left", "right", "dimension")
                if hasattr(r, k)
            )
            layers.append((type(r).__name__, props))
    legend = sorted(
        str(getattr(item.label, "value", item.label))
        for leg in fig.select(type=Legend)
        for item in leg.items
    )
    return {
        "title": fig.title.text if fig.title is not None else None,
        "x_range": (round(fig.x_range.start, 9), round(fig.x_range.end, 9)),
        "y_range": (round(fig.y_range.start, 9), round(fig.y_range.end, 9)),
        "layers": sorted(layers),
        "legend": legend,
    }
