"""What a Bokeh figure shows: title, axis ranges and ticks, visible layers and their data,
colour ranges, legend."""

from __future__ import annotations

from typing import Any

import numpy as np
from bokeh.models import ColorMapper, FixedTicker, GlyphRenderer, Legend


def _column(value: Any) -> Any:
    arr = np.asarray(value, dtype=object)
    try:
        flat = np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in value])
    except (TypeError, ValueError):
        try:
            flat = np.asarray(value, dtype=float).ravel()
        except (TypeError, ValueError):
            return tuple(str(v) for v in arr.ravel())
    # the sum, and a position-weighted sum that sees the order (e.g. a flipped image)
    weights = np.arange(1, flat.size + 1)
    return (
        "len",
        flat.size,
        "sum",
        round(float(np.nansum(flat)), 9),
        "wsum",
        round(float(np.nansum(flat * weights)), 6),
    )


def _ticks(axes: Any) -> Any:
    out = []
    for axis in axes:
        if isinstance(axis.ticker, FixedTicker):
            labels = {round(float(k), 9): v for k, v in axis.major_label_overrides.items()}
            out.append(
                (tuple(round(float(t), 9) for t in axis.ticker.ticks), sorted(labels.items()))
            )
    return out


def summary(fig: Any) -> dict[str, Any]:
    layers = []
    mappers = set()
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
                for prop in r.glyph.properties_with_values(include_defaults=False).values():
                    transform = getattr(prop, "transform", None)
                    if isinstance(transform, ColorMapper):
                        mappers.add((round(transform.low, 9), round(transform.high, 9)))
                mapper = getattr(r.glyph, "color_mapper", None)
                if isinstance(mapper, ColorMapper):
                    mappers.add((round(mapper.low, 9), round(mapper.high, 9)))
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
        "ticks": (_ticks(fig.xaxis), _ticks(fig.yaxis)),
        "layers": sorted(layers),
        "colour_ranges": sorted(mappers),
        "legend": legend,
    }
