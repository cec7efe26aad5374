"""Contained fixes for five costs that Bokeh 3.9 pays for every model of a page.

A dashboard page is some 220 Bokeh models. Bokeh recomputes, for each of them, facts
that depend only on the model's class, and reads every property to serialise or walk
the few that are set:

1. **Serialisation** (:func:`query_properties_with_values`). ``HasProps.to_serializable``
   asks ``query_properties_with_values(include_defaults=False)``, which reads the value
   of *every* property (each unset one through its default: the overridden defaults of
   the whole MRO, a copy and a validation) and then keeps only those that were set or
   have an unstable default. The full read has one other effect: a required property
   never set raises ``UnsetValueError`` (bokeh/bokeh#12565). This version reads the
   properties it keeps, and those without a default (so that the error is the same).
   Unstable defaults are filled in by ``HasProps.__init__`` (bokeh/bokeh#11959; with 5,
   a plain container at its first read, which made unmodified is weeded out anyway), so
   the properties it does not read have no side effect to keep.
2. **Unstable defaults at construction** (:func:`has_unstable_default`).
   ``HasProps.__init__`` asks every property of the new model whether its default is
   unstable, which walks the property's type parameters (and theirs) each time; the
   answer depends on the property and the model's class only, and is kept per pair.
3. **Overridden defaults** (:func:`overridden_defaults`). ``HasProps._overridden_defaults``
   merges ``__overridden_defaults__`` along the class's MRO at every read of an unset
   property; it is kept per class (read-only: Bokeh's callers only read it).
4. **The model walk** (:func:`visit_immediate_value_references`,
   :func:`visit_value_and_its_immediate_references`). Bokeh finds a document's models
   (``Document.models.recompute``, after every root or child added;
   ``Model.references``, ``Model.select``) by reading every property that may refer to a
   model, each unset one through its default (the theme looked up, a copy and a
   validation), though such a default is ``None`` or another value without models, and
   runs ``from .model import Model`` for every value it visits. This version reads the
   properties that are set, filled in (unstable defaults) or themed, and, where a
   default is not filled in, those whose class default is made per instance (a
   constructor's ``Intrinsic`` or ``destroy`` leaves it unfilled), holds a model (in
   Panel 1.9 one: TooltipIcon's shared Tooltip) or is missing (reading it raises, as in
   Bokeh); kept per class, with Model imported once: the same models, visited in the
   same order. One ``recompute()`` of a page of
   642 models (every tab built): 41 ms in Bokeh, 9 ms with it.
5. **Container defaults filled in at construction** (:func:`init`). ``HasProps.__init__``
   reads every property that has an unstable default (a theme lookup, a copy, a
   validation and a wrapper that tracks mutations, each), so that a default made per
   instance exists from the start. Most of them are plain empty containers (``tags``,
   ``css_classes``, ``stylesheets``, ``js_property_callbacks``, ... of every model),
   which Bokeh makes, wraps and registers the same way when they are first read
   (``PropertyDescriptor._get_default``); serialised unread or read, a wrapped container
   left as it was is weeded out alike (see 1), and the walk (4) finds no model in one.
   This version fills in at construction only the others: defaults made by a function
   (a model, a new object), class defaults that hold a model, and those Bokeh does not
   wrap (a ``Seq``'s list, which is sent); a first read's fill-in is atomic
   (:func:`get_default`), since a read can now write. One difference remains: a class
   default changed after a model is built (nothing in Bokeh or Panel does) reaches a
   model not read before. Served, 16 interleaved pages against the first four
   (benchmarks/classroom.py --only pages, a slow hour): 0.292 -> 0.202 s.

Measured in-process for the first three (benchmarks/classroom_profile.py, medians of 15
pages, two runs): a
page cost 0.312-0.315 s of CPU without them and 0.177-0.182 s with them (serialising it:
99 against 18 ms); served, 0.357 against 0.218 s (benchmarks/classroom.py).
tests/app/test_app_bokeh_fixes.py holds each to Bokeh's own method (every model class,
every model of a page, and a whole page's JSON built both ways).

:func:`install` puts them in place only on the Bokeh versions they were checked on
(:data:`CHECKED`); on any other it leaves Bokeh as it is and logs that
(``MUSCLE_DASHBOARD_BOKEH_FIXES=0`` leaves it as it is too). The upstream
report: docs/upstream-bokeh-per-model-costs.md.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import bokeh
import bokeh.model.util as model_util
from bokeh.core.has_props import HasProps
from bokeh.core.property.descriptors import (
    AliasPropertyDescriptor,
    PropertyDescriptor,
    UnsetValueError,
)
from bokeh.core.property.singletons import Intrinsic, Undefined
from bokeh.core.property.wrappers import PropertyValueContainer
from bokeh.model import Model
from bokeh.util.dataclasses import entries, is_dataclass

__all__ = [
    "CHECKED",
    "ORIGINAL",
    "get_default",
    "has_unstable_default",
    "init",
    "install",
    "installed",
    "overridden_defaults",
    "query_properties_with_values",
    "uninstall",
    "visit_immediate_value_references",
    "visit_value_and_its_immediate_references",
]

log = logging.getLogger("muscle_dashboard")

#: Bokeh versions whose methods these were compared with
CHECKED = ("3.9.2",)
#: Bokeh's own methods, by the name this module replaces (the tests' reference)
ORIGINAL: dict[str, Any] = {
    "__init__": HasProps.__init__,
    "_get_default": PropertyDescriptor._get_default,
    "query_properties_with_values": HasProps.query_properties_with_values,
    "has_unstable_default": PropertyDescriptor.has_unstable_default,
    "_overridden_defaults": HasProps.__dict__["_overridden_defaults"].__func__,
    "visit_immediate_value_references": model_util.visit_immediate_value_references,
    "visit_value_and_its_immediate_references": (
        model_util.visit_value_and_its_immediate_references
    ),
}

_OVERRIDDEN: dict[type, Mapping[str, Any]] = {}
_UNSTABLE: dict[tuple[PropertyDescriptor[Any], type], bool] = {}
_UNDEFINED: dict[type, frozenset[str]] = {}
_READ_DEFAULTS: dict[type, frozenset[str]] = {}
_FILLED_AT_INIT: dict[type, tuple[str, ...]] = {}
_PLAIN_CONTAINERS = frozenset({list, dict, set})
_THEMED_VALUES = HasProps.themed_values
_SCALARS = frozenset({int, float, str})
_warned: list[bool] = []


def overridden_defaults(cls: type[HasProps]) -> Mapping[str, Any]:
    """Bokeh's ``HasProps._overridden_defaults``, merged once per class (read-only)."""
    merged = _OVERRIDDEN.get(cls)
    if merged is None:
        merged = _OVERRIDDEN[cls] = MappingProxyType(ORIGINAL["_overridden_defaults"](cls))
    return merged


def has_unstable_default(self: PropertyDescriptor[Any], obj: HasProps) -> bool:
    """Bokeh's ``PropertyDescriptor.has_unstable_default``, answered once per model class."""
    key = (self, type(obj))
    answer = _UNSTABLE.get(key)
    if answer is None:
        answer = _UNSTABLE[key] = bool(ORIGINAL["has_unstable_default"](self, obj))
    return answer


def _undefined_by_default(cls: type[HasProps]) -> frozenset[str]:
    """The properties of ``cls`` without a default (reading them unset raises)."""
    names = _UNDEFINED.get(cls)
    if names is None:
        overridden = ORIGINAL["_overridden_defaults"](cls)
        names = frozenset(
            name
            for name in cls.properties(_with_props=True)
            if overridden.get(name, cls.lookup(name).property._default) is Undefined
        )
        _UNDEFINED[cls] = names
    return names


def query_properties_with_values(
    self: HasProps,
    query: Callable[[Any], bool],
    *,
    include_defaults: bool = True,
    include_undefined: bool = False,
) -> dict[str, Any]:
    """Bokeh's ``HasProps.query_properties_with_values``, reading only what it returns."""
    if include_defaults:
        return ORIGINAL["query_properties_with_values"](
            self, query, include_defaults=True, include_undefined=include_undefined
        )
    themed = self.themed_values() or {}
    selected = self._property_values.keys() | self._unstable_default_values.keys() | themed.keys()
    undefined = _undefined_by_default(type(self))
    result: dict[str, Any] = {}
    for key in self.properties(_with_props=True):  # Bokeh's order
        if key not in selected and key not in undefined:
            continue
        descriptor = self.lookup(key)
        if not query(descriptor):
            continue
        if key not in selected:
            # never set and without a default: Bokeh raises UnsetValueError, or, asked
            # to include such properties, returns them as Undefined
            if include_undefined:
                result[key] = Undefined
            else:
                descriptor.get_value(self)
            continue
        try:
            value = descriptor.get_value(self)
        except UnsetValueError:  # a required property filled in with nothing: as Bokeh
            if include_undefined:
                result[key] = Undefined
                continue
            raise
        if (
            key not in themed
            and isinstance(value, PropertyValueContainer)
            and key in self._unstable_default_values
        ):
            continue  # an unmodified container default, as Bokeh weeds it out
        result[key] = value
    return result


def _read_defaults(cls: type[HasProps]) -> frozenset[str]:
    """The properties of ``cls`` that may refer to models and whose default must be read
    when it is not filled in: one made per instance (callable; ``__init__`` fills those
    in, unless a constructor argument of ``Intrinsic`` skipped it or ``destroy`` cleared
    it), one that holds a model, or none at all (reading it raises, as in Bokeh)."""
    names = _READ_DEFAULTS.get(cls)
    if names is None:
        found = []
        overridden = ORIGINAL["_overridden_defaults"](cls)
        for name, prop in cls.properties_with_refs().items():
            default = overridden.get(name, prop._default)
            if default is Undefined or callable(default):
                found.append(name)
            else:
                hits: list[Any] = []
                visit_value_and_its_immediate_references(default, hits.append)
                if hits:
                    found.append(name)
        names = _READ_DEFAULTS[cls] = frozenset(found)
    return names


def visit_value_and_its_immediate_references(obj: Any, visitor: Callable[[Any], None]) -> None:
    """Bokeh's ``bokeh.model.util.visit_value_and_its_immediate_references``, the same
    steps without the ``from .model import Model`` that Bokeh's runs at every value
    visited (most of a walk's time once the properties are read as above)."""
    typ = type(obj)
    if typ in _SCALARS:
        return
    if typ is list or issubclass(typ, list | tuple):
        for item in obj:
            visit_value_and_its_immediate_references(item, visitor)
    elif issubclass(typ, dict):
        for key, value in obj.items():
            visit_value_and_its_immediate_references(key, visitor)
            visit_value_and_its_immediate_references(value, visitor)
    elif issubclass(typ, HasProps):
        if issubclass(typ, Model):
            visitor(obj)
        else:
            visit_immediate_value_references(obj, visitor)
    elif is_dataclass(obj):
        for _, value in entries(obj):
            visit_value_and_its_immediate_references(value, visitor)


def visit_immediate_value_references(value: Any, visitor: Callable[[Any], None]) -> None:
    """Bokeh's ``bokeh.model.util.visit_immediate_value_references``, reading only the
    properties that can hold a model: set, filled in, themed, or a default with one (or
    without a default: Bokeh's read raises). Values are read where Bokeh's
    ``PropertyDescriptor._get`` reads them."""
    visit = model_util.visit_value_and_its_immediate_references
    if not isinstance(value, HasProps):
        visit(value, visitor)
        return
    cls = type(value)
    own = getattr(value, "_property_values", None)
    if own is None:  # before HasProps.__init__: Bokeh's walk says so when it reads
        ORIGINAL["visit_immediate_value_references"](value, visitor)
        return
    unstable = value._unstable_default_values
    if cls.themed_values is _THEMED_VALUES:  # Bokeh's: its attribute, without __getattr__
        theme = value.__dict__.get("__themed_values__")
    else:
        theme = value.themed_values()
    read = _read_defaults(cls)
    for attr in cls.properties_with_refs():  # Bokeh's order
        if attr in own:
            child = own[attr]
        elif theme is not None and attr in theme:
            child = getattr(value, attr)
        elif attr in unstable:
            child = unstable[attr]
        elif attr in read:
            child = getattr(value, attr)
        else:
            continue
        # Bokeh's read refuses a value never set (Required: UnsetValueError)
        visit(getattr(value, attr) if child is Undefined else child, visitor)


def filled_at_init(cls: type[HasProps]) -> tuple[str, ...]:
    """The properties of ``cls`` whose unstable default :func:`init` fills in, in
    Bokeh's order: all of Bokeh's but those whose default is a plain container (list,
    dict, set) without a model in it, which Bokeh wraps to track its mutations."""
    names = _FILLED_AT_INIT.get(cls)
    if names is None:
        overridden = ORIGINAL["_overridden_defaults"](cls)
        found = []
        for name in cls.properties(_with_props=True):
            descriptor = cls.lookup(name)
            if isinstance(descriptor, AliasPropertyDescriptor):
                continue  # Bokeh's fill-in through an alias fills its property, listed too
            # the class stands in for an instance: Bokeh's answer reads class attributes
            if not ORIGINAL["has_unstable_default"](descriptor, cls):
                continue
            default = overridden.get(name, descriptor.property._default)
            if type(default) in _PLAIN_CONTAINERS:
                hits: list[Any] = []
                visit_value_and_its_immediate_references(default, hits.append)
                made = descriptor.property.themed_default(cls, name, None)
                if not hits and isinstance(made, PropertyValueContainer):
                    # made when first read, as Bokeh makes it; serialised unmodified, it
                    # is weeded out (a Seq's plain list is not: filled in, and sent)
                    continue
            found.append(name)
        names = _FILLED_AT_INIT[cls] = tuple(found)
    return names


def get_default(self: PropertyDescriptor[Any], obj: HasProps) -> Any:
    """Bokeh's ``PropertyDescriptor._get_default``, with the fill-in of an unstable
    default made atomic (``dict.setdefault``): with :func:`init` a model's first read of
    a container writes it, and two threads reading it at once kept two containers (a
    change made through the one not kept was lost). Bokeh fills them in at
    construction, before any other thread sees the model."""
    name = self.name
    if name in obj._property_values:
        # this shouldn't happen because we should have checked before _get_default()
        raise RuntimeError(
            "Bokeh internal error, does not handle the case of self.name already in "
            "_property_values"
        )
    themed_values = obj.themed_values()
    is_themed = themed_values is not None and name in themed_values
    unstable_dict = obj._unstable_themed_values if is_themed else obj._unstable_default_values
    if name in unstable_dict:
        return unstable_dict[name]
    default = self.instance_default(obj)
    if self.has_unstable_default(obj):
        if isinstance(default, PropertyValueContainer):
            default._register_owner(obj, self)
        default = unstable_dict.setdefault(name, default)  # another thread's may be first
    return default


def init(self: HasProps, **properties: Any) -> None:
    """Bokeh's ``HasProps.__init__``, filling in only the defaults of
    :func:`filled_at_init` (the others are filled in when first read)."""
    super(HasProps, self).__init__()
    self._property_values = {}
    self._unstable_default_values = {}
    self._unstable_themed_values = {}
    for name, value in properties.items():
        if value is Undefined or value is Intrinsic:
            continue
        setattr(self, name, value)
    for name in filled_at_init(type(self)):
        if name not in properties:
            self.lookup(name)._get(self)  # fills in ``_unstable_*_values``
    self._initialized = True


def installed() -> bool:
    """Whether Bokeh uses this module's versions."""
    return HasProps.query_properties_with_values is query_properties_with_values


def install() -> bool:
    """Put the five in place for every Bokeh model of this process, if this Bokeh is one
    they were checked on. Returns whether they are in use."""
    if installed():
        return True
    off = os.environ.get("MUSCLE_DASHBOARD_BOKEH_FIXES", "1").strip() == "0"
    if off or bokeh.__version__ not in CHECKED:
        if not _warned:  # once per process
            _warned.append(True)
            if off:
                log.info("MUSCLE_DASHBOARD_BOKEH_FIXES=0: Bokeh's own per-model costs")
            else:
                log.warning(
                    "bokeh %s: its per-model costs are left as they are (the fixes were "
                    "checked on %s); a page open costs some 40 %% more",
                    bokeh.__version__,
                    ", ".join(CHECKED),
                )
        return False
    HasProps._overridden_defaults = classmethod(overridden_defaults)  # type: ignore[assignment]
    PropertyDescriptor.has_unstable_default = has_unstable_default  # type: ignore[method-assign]
    HasProps.query_properties_with_values = query_properties_with_values  # type: ignore[method-assign]
    HasProps.__init__ = init  # type: ignore[method-assign]
    PropertyDescriptor._get_default = get_default  # type: ignore[method-assign]
    # looked up as a global by collect_filtered_models and its helper, in that module
    model_util.visit_immediate_value_references = visit_immediate_value_references
    model_util.visit_value_and_its_immediate_references = visit_value_and_its_immediate_references
    return True


def uninstall() -> None:
    """Bokeh's own methods again (for tests)."""
    HasProps._overridden_defaults = classmethod(ORIGINAL["_overridden_defaults"])  # type: ignore[assignment]
    PropertyDescriptor.has_unstable_default = ORIGINAL["has_unstable_default"]  # type: ignore[method-assign]
    HasProps.query_properties_with_values = ORIGINAL["query_properties_with_values"]  # type: ignore[method-assign]
    HasProps.__init__ = ORIGINAL["__init__"]  # type: ignore[method-assign]
    PropertyDescriptor._get_default = ORIGINAL["_get_default"]  # type: ignore[method-assign]
    model_util.visit_immediate_value_references = ORIGINAL["visit_immediate_value_references"]
    model_util.visit_value_and_its_immediate_references = ORIGINAL[
        "visit_value_and_its_immediate_references"
    ]
