"""One place that turns a raw value into a model setting or a clear refusal.

The allowed ranges live on the ``param`` parameters of :class:`~muscle_core.muscle.Muscle`
and :class:`~muscle_core.chain.Chain`; the command line and the dashboard both ask here,
so a refusal reads the same everywhere: "chi_bm must be a number in [0, 1]; got 2".
"""

from __future__ import annotations

import math
import re
from typing import Any

import param

from .chain import Chain
from .muscle import Muscle

__all__ = ["MODEL_PARAMETERS", "allowed", "check", "coerce"]

#: every model setting by its paper name -> the class that declares it, in the order a
#: user meets them (the chain's geometry first, then the material, then the constants)
_ORDER: list[tuple[str, type[param.Parameterized]]] = [
    ("lambda_m", Chain),
    ("segments", Chain),
    ("chi_bm", Muscle),
    ("kappa_ratio", Muscle),
    ("nu", Muscle),
    ("activation", Muscle),
    ("curves", Muscle),
    ("lame", Muscle),
    ("perturbation", Chain),
    ("seed", Chain),
    ("t_end", Chain),
    ("frames", Chain),
    ("model", Chain),
    ("f0", Muscle),
    ("length", Muscle),
    ("eps0", Muscle),
    ("sigma0", Muscle),
    ("density", Muscle),
]
MODEL_PARAMETERS: dict[str, type[param.Parameterized]] = dict(_ORDER)


def allowed(p: param.Parameter) -> str:
    """Human description of what a parameter accepts, e.g. 'a number in (0, 10000]'."""
    if isinstance(p, param.Selector):
        return "one of " + ", ".join(str(o) for o in p.objects)
    if isinstance(p, param.Number):
        lo, hi = p.bounds or (None, None)
        inc_lo, inc_hi = p.inclusive_bounds
        kind = "a whole number" if isinstance(p, param.Integer) else "a number"
        if lo is None and hi is None:
            return f"{kind}"
        left = "[" if inc_lo else "("
        right = "]" if inc_hi else ")"
        return f"{kind} in {left}{_fmt(lo, '-inf')}, {_fmt(hi, 'inf')}{right}"
    return type(p).__name__


_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NONFINITE = {f"{sign}{word}" for sign in ("", "+", "-") for word in ("nan", "inf", "infinity")}


def coerce(
    owner: type[param.Parameterized], name: str, value: Any, *, label: str | None = None
) -> Any:
    """Parse ``value`` (possibly a string) for parameter ``name`` of ``owner`` and check it.

    Raises ValueError with a one-line message naming ``label`` (default: ``name``) and the
    allowed range.
    """
    p = owner.param[name]
    label = label or name
    if isinstance(p, param.Number) and not isinstance(value, bool):
        refused = ValueError(f"{label} must be {allowed(p)}; got {value!r}")
        text = value.strip() if isinstance(value, str) else None
        # a number as written in a URL or a shell: ASCII digits only (float() also takes
        # "1_0" and other scripts' digits), or nan/inf, refused below by range
        if text is not None and not (_NUMBER.fullmatch(text) or text.lower() in _NONFINITE):
            raise refused
        try:
            num = float(value)
        except (TypeError, ValueError):
            raise refused from None
        if text is not None and not math.isfinite(num) and _NUMBER.fullmatch(text):
            raise refused  # "1e309" overflows: say what was written, not "inf"
        if isinstance(p, param.Integer):
            if not math.isfinite(num) or num != int(num):
                raise ValueError(f"{label} must be {allowed(p)}; got {value!r}")
            value = int(num)
        else:
            value = num + 0.0  # -0 is 0: a signed zero would be shown and linked as "-0"
    return check(owner, name, value, label=label)


def check(
    owner: type[param.Parameterized], name: str, value: Any, *, label: str | None = None
) -> Any:
    """Return ``value`` if parameter ``name`` of ``owner`` accepts it; ValueError otherwise."""
    p = owner.param[name]
    label = label or name
    bad = ValueError(f"{label} must be {allowed(p)}; got {_show(value)}")
    if isinstance(p, param.Selector):
        if value not in p.objects:
            raise bad
        return value
    if isinstance(p, param.Number):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        if not math.isfinite(value):
            raise bad
        lo, hi = p.bounds or (None, None)
        inc_lo, inc_hi = p.inclusive_bounds
        if lo is not None and (value < lo or (value == lo and not inc_lo)):
            raise bad
        if hi is not None and (value > hi or (value == hi and not inc_hi)):
            raise bad
    return value


def _fmt(x: float | None, default: str) -> str:
    if x is None:
        return default
    return str(x) if isinstance(x, int) else f"{x:g}"  # a seed's 4294967295 in full


def _show(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else repr(v)
