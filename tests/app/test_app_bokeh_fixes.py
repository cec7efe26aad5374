"""The contained Bokeh fixes (muscle_dashboard.bokeh_fixes) against Bokeh's own methods."""

import json
import re

import bokeh
import pytest
from bokeh.core.has_props import HasProps
from bokeh.core.property.descriptors import UnsetValueError
from bokeh.core.property.singletons import Undefined
from bokeh.document import Document
from bokeh.model import Model
from bokeh.models import Plot, Slider
from muscle_dashboard import bokeh_fixes as bf


@pytest.fixture
def bokeh_own():
    """Bokeh's own methods for the test, whatever was installed before; restored after."""
    was = bf.installed()
    bf.uninstall()
    yield
    if was:
        bf.install()
    else:
        bf.uninstall()


def _model_classes() -> list[type]:
    import bokeh.models  # noqa: F401  (every model class registered)
    import panel.models  # noqa: F401

    return sorted(Model.model_class_reverse_map.values(), key=lambda c: c.__qualified_model__)


def _page() -> Document:
    """A whole dashboard page, every tab built (map, trajectories, paper, downloads)."""
    import panel as pn
    from muscle_dashboard import layout
    from muscle_dashboard.dashboard import Dashboard

    doc = Document()
    dash = Dashboard(executor=None)
    root = pn.Column(
        *dash.sidebar(), *dash.main(), layout._more(dash), *layout._paper(dash)
    ).get_root(doc)
    doc.add_root(root)
    doc._test_dash = dash  # kept alive with the document
    return doc


def _normalised_json(doc: Document) -> str:
    """The document as sent, buffers inline, with model ids and Panel's object names
    ("Bokeh00126") numbered by first appearance: two builds of one page differ only there."""
    text = json.dumps(doc.to_json(deferred=False), sort_keys=True, default=repr)
    ids: dict[str, str] = {}
    return re.sub(
        r'"(p\d+|[A-Z][A-Za-z]*\d{5})"',
        lambda m: ids.setdefault(m.group(0), f'"#{len(ids)}"'),
        text,
    )


def test_a_page_built_and_sent_with_the_fixes_is_the_page_without_them(bokeh_own):
    without = _normalised_json(_page())
    assert bf.install()
    with_fixes = _normalised_json(_page())
    assert len(with_fixes) > 50_000
    assert with_fixes == without


def test_a_page_built_without_property_checks_is_the_page_built_with_them():
    """Pages after a process's first are built without Bokeh's property checks
    (server.property_checks): the checks change nothing in a page that passes them."""
    from bokeh.core.property.validation import validate

    checked = _normalised_json(_page())
    with validate(False):
        page = _page()
    unchecked = _normalised_json(page)  # sent with the checks on (module server)
    assert len(unchecked) > 50_000
    assert unchecked == checked
    # why never sent without them: Bokeh 3.9 then sends the page's fields as values
    with validate(False):
        sent_unchecked = _normalised_json(page)
    assert sent_unchecked != checked and '"type": "value", "value": {"field"' in sent_unchecked


@pytest.mark.parametrize("include_undefined", [False, True])
def test_every_page_model_gives_bokehs_properties(bokeh_own, include_undefined):
    doc = _page()

    def serialized(d):
        return d.serialized

    theirs_fn = bf.ORIGINAL["query_properties_with_values"]
    for model in doc.models:
        theirs = theirs_fn(
            model, serialized, include_defaults=False, include_undefined=include_undefined
        )
        ours = bf.query_properties_with_values(
            model, serialized, include_defaults=False, include_undefined=include_undefined
        )
        assert list(ours) == list(theirs), type(model).__name__  # same keys, same order
        for key, value in theirs.items():
            assert ours[key] is value or ours[key] == value, (type(model).__name__, key)
    assert len(doc.models) > 250


def test_every_model_class_has_bokehs_class_facts():
    classes = _model_classes()
    assert len(classes) > 300
    for cls in classes:
        assert dict(bf.overridden_defaults(cls)) == bf.ORIGINAL["_overridden_defaults"](cls)
        stand_in = object.__new__(cls)  # has the class's attributes, needs no __init__
        for name in cls.properties(_with_props=True):
            descriptor = cls.lookup(name)
            answers = []
            for method in (bf.ORIGINAL["has_unstable_default"], bf.has_unstable_default):
                try:
                    answers.append(bool(method(descriptor, stand_in)))
                except AttributeError as exc:  # a deprecated alias: Bokeh's fails as well
                    answers.append(type(exc))
            assert answers[0] == answers[1], (cls, name)


def _visits(fn, value) -> list[str]:
    """The models ``fn`` (a visit_immediate_value_references) hands its visitor, in order
    (by model id: Bokeh reads a model-holding default as a copy, of the same id)."""
    seen: list[str] = []
    fn(value, lambda obj: seen.append(obj.id))
    return seen


def test_the_model_walk_visits_what_bokehs_visits_for_every_page_model(bokeh_own):
    doc = _page()
    theirs_fn = bf.ORIGINAL["visit_immediate_value_references"]
    visited = 0
    for model in doc.models:
        theirs = _visits(theirs_fn, model)
        assert _visits(bf.visit_immediate_value_references, model) == theirs, model
        visited += len(theirs)
    assert visited > 500
    # and so the whole document's models, found through Bokeh's own walk
    ours = {m.id for m in doc.models}
    assert bf.install()
    doc.models.recompute()
    assert {m.id for m in doc.models} == ours


def test_the_model_walk_visits_what_bokehs_visits_for_every_model_class():
    classes = _model_classes()
    built = raised = 0
    holding: dict[str, frozenset[str]] = {}
    for cls in classes:
        try:
            model = cls()
        except Exception:  # a model that needs arguments (the page test covers many)
            continue
        built += 1
        answers = []
        for fn in (
            bf.ORIGINAL["visit_immediate_value_references"],
            bf.visit_immediate_value_references,
        ):
            try:
                answers.append(_visits(fn, model))
            except UnsetValueError as exc:  # a required property never set: both raise
                answers.append(str(exc))
        assert answers[0] == answers[1], cls
        raised += isinstance(answers[0], str)
        overridden = bf.ORIGINAL["_overridden_defaults"](cls)
        held = {  # the class defaults it reads that are values (neither made nor missing)
            name
            for name in bf._read_defaults(cls)
            if not callable(d := overridden.get(name, cls.lookup(name).property._default))
            and d is not Undefined
        }
        if held:  # hold a model
            holding[cls.__name__] = frozenset(held)
    assert built > 250 and raised > 0
    # Panel 1.9's one (a Tooltip shared by every icon): read, so its model is found
    assert holding == {"TooltipIcon": frozenset({"description"})}


def test_the_model_walk_reads_defaults_that_were_never_filled_in(bokeh_own):
    """A callable default skipped by a constructor's Intrinsic (Bokeh's own
    DataTable.from_data makes such columns) or cleared by destroy(): Bokeh's read makes
    it, and visits it; so does this walk."""
    from bokeh.core.property.singletons import Intrinsic
    from bokeh.models import TableColumn

    column = TableColumn(formatter=Intrinsic)
    assert "formatter" not in column._unstable_default_values  # not filled in
    ours = _visits(bf.visit_immediate_value_references, column)
    theirs = _visits(
        bf.ORIGINAL["visit_immediate_value_references"], TableColumn(formatter=Intrinsic)
    )
    assert len(ours) == len(theirs) == 2  # the formatter made by the read, and the editor
    assert ours[0] == column.formatter.id
    plot = Plot()
    plot.destroy()
    theirs = _visits(bf.ORIGINAL["visit_immediate_value_references"], plot)
    assert _visits(bf.visit_immediate_value_references, plot) == theirs


def test_the_model_walk_reads_themed_values_and_model_defaults():
    from bokeh.core.properties import Instance, Nullable
    from bokeh.models import ColumnDataSource, Title

    plot = Plot()
    plot.apply_theme({"title": Title(text="themed")})  # a theme's model, not a default
    theirs = _visits(bf.ORIGINAL["visit_immediate_value_references"], plot)
    assert plot.title.id in theirs
    assert _visits(bf.visit_immediate_value_references, plot) == theirs

    shared = ColumnDataSource()

    class WithModelDefault(Model):  # a stable default that holds a model
        __implementation__ = None
        source = Nullable(Instance(ColumnDataSource), default=shared)

    assert bf._read_defaults(WithModelDefault) == frozenset({"source"})
    holder = WithModelDefault()
    assert _visits(bf.visit_immediate_value_references, holder) == [shared.id]
    assert _visits(bf.ORIGINAL["visit_immediate_value_references"], holder) == [shared.id]


def test_the_value_walk_visits_what_bokehs_visits_in_every_kind_of_value(bokeh_own):
    from dataclasses import dataclass

    from bokeh.core.has_props import HasProps
    from bokeh.core.properties import Instance, List
    from bokeh.models import ColumnDataSource, Range1d

    a, b, c = ColumnDataSource(), Range1d(), Plot()

    class Holder(HasProps):  # a HasProps that is not a Model: walked into
        items = List(Instance(Model))

    @dataclass
    class Pair:
        first: object
        second: object

    value = [
        1, 2.5, "x", None, (a, [b, {"k": c, a: (b,)}]), Pair(c, [a]), Holder(items=[b, c]),
        {1, 2}, frozenset(),
    ]  # fmt: skip
    theirs = _visits(bf.ORIGINAL["visit_value_and_its_immediate_references"], value)
    assert theirs == [a.id, b.id, c.id, a.id, b.id, c.id, a.id, b.id, c.id]
    assert _visits(bf.visit_value_and_its_immediate_references, value) == theirs


def _built(cls, init):
    """A default instance of ``cls`` made by ``init`` (Bokeh's or the fix's), or None."""
    was = HasProps.__init__
    HasProps.__init__ = init
    try:
        return cls()
    except Exception:  # a model that needs arguments (the page test covers many)
        return None
    finally:
        HasProps.__init__ = was


def _comparable(value):
    """A property value with every model in it replaced by its class (ids differ)."""
    if isinstance(value, Model):
        return ("model", type(value).__qualified_model__)
    if isinstance(value, dict):
        return {k: _comparable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_comparable(v) for v in value]
    return value


def test_every_model_class_built_by_the_fix_is_bokehs_model():
    """Fix 5: a default instance of every registered class serialises as Bokeh's does,
    unread and after every property is read, and then holds the same defaults."""

    def serialized(model):  # as sent (a required property never set: Undefined)
        return {
            k: _comparable(v)
            for k, v in bf.query_properties_with_values(
                model, lambda d: d.serialized, include_defaults=False, include_undefined=True
            ).items()
        }

    built = lazy = 0
    for cls in _model_classes():
        theirs, ours = _built(cls, bf.ORIGINAL["__init__"]), _built(cls, bf.init)
        if theirs is None:
            continue
        built += 1
        # fresh instances: the walk (fix 4) finds the models Bokeh's walk finds
        walks = []
        for fn, model in (
            (bf.ORIGINAL["visit_immediate_value_references"], theirs),
            (bf.visit_immediate_value_references, ours),
        ):
            try:
                found: list = []
                fn(model, found.append)
                walks.append([type(m).__qualified_model__ for m in found])
            except UnsetValueError as exc:
                walks.append(str(exc).split("(")[0])
        assert walks[0] == walks[1], cls
        assert set(ours._unstable_default_values) <= set(theirs._unstable_default_values)
        lazy += len(theirs._unstable_default_values) - len(ours._unstable_default_values)
        sent = serialized(theirs)
        assert serialized(ours) == sent, cls

        def bokehs(model):
            return {
                k: _comparable(v)
                for k, v in bf.ORIGINAL["query_properties_with_values"](
                    model, lambda d: d.serialized, include_defaults=False, include_undefined=True
                ).items()
            }

        assert bokehs(theirs) == sent, cls
        assert bokehs(_built(cls, bf.init)) == sent, cls  # Bokeh's query fills in as it reads
        for name in cls.properties(_with_props=True):
            for model in (theirs, ours):
                try:
                    getattr(model, name)
                except Exception:  # a required property never set, or a deprecated alias
                    pass
        assert ours._unstable_default_values.keys() == theirs._unstable_default_values.keys()
        assert {k: _comparable(v) for k, v in ours._unstable_default_values.items()} == {
            k: _comparable(v) for k, v in theirs._unstable_default_values.items()
        }, cls
        assert serialized(ours) == serialized(theirs) == sent, cls
        other = _built(cls, bf.init)
        for name, value in ours._unstable_default_values.items():
            if isinstance(value, list | dict | set):  # each instance has its own
                assert getattr(other, name) is not value, (cls, name)
    assert built > 250 and lazy > 2000


def test_a_default_filled_in_when_first_read_tracks_its_changes():
    from bokeh.models import Div

    for init in (bf.ORIGINAL["__init__"], bf.init):
        div = _built(Div, init)
        # Bokeh's made at construction, the fix's at the first read
        assert ("css_classes" in div._unstable_default_values) is (init is not bf.init)
        seen = []
        div.on_change("css_classes", lambda attr, old, new, seen=seen: seen.append(list(new)))
        div.css_classes.append("x")
        sent = bf.query_properties_with_values(div, lambda d: d.serialized, include_defaults=False)
        assert seen == [["x"]] and sent["css_classes"] == ["x"], init
        assert div.css_classes is div.css_classes  # one list, kept


def test_two_threads_reading_a_default_first_share_one_container(monkeypatch):
    """With the fix, a first read writes the default: two threads that make it at once
    keep one container (Bokeh's own fill-in kept the second, and a change made through
    the first was lost)."""
    import threading

    from bokeh.core.property.descriptors import PropertyDescriptor
    from bokeh.models import Div

    descriptor = Div.lookup("css_classes")
    made = descriptor.instance_default
    barrier = threading.Barrier(2)

    def slow_default(obj):  # both threads have made their default before either stores
        value = made(obj)
        barrier.wait(timeout=5)
        return value

    monkeypatch.setattr(descriptor, "instance_default", slow_default)
    for get_default, shared in ((bf.ORIGINAL["_get_default"], False), (bf.get_default, True)):
        monkeypatch.setattr(PropertyDescriptor, "_get_default", get_default)
        div = _built(Div, bf.init)
        got: list = []
        threads = [
            threading.Thread(target=lambda got=got, div=div: got.append(div.css_classes))
            for _ in "ab"
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=10)
        assert len(got) == 2 and (got[0] is got[1]) is shared
        for value in got:
            value.append("x")  # through either: the model changes
        assert div.css_classes == (["x", "x"] if shared else ["x"])


def test_overridden_defaults_cannot_be_changed_through_the_cache():
    with pytest.raises(TypeError):
        bf.overridden_defaults(Plot)["outline_line_color"] = "red"  # type: ignore[index]


def test_an_unset_required_property_still_raises_or_is_undefined():
    slider = Slider(start=0, end=1, step=0.1)  # no value: Bokeh refuses to serialise it
    methods = (bf.ORIGINAL["query_properties_with_values"], bf.query_properties_with_values)
    for method in methods:
        with pytest.raises(UnsetValueError, match="value"):
            method(slider, lambda d: d.serialized, include_defaults=False)
    both = [
        method(slider, lambda d: d.serialized, include_defaults=False, include_undefined=True)
        for method in methods
    ]
    assert both[0] == both[1] and "value" in both[0]


def test_themed_values_are_kept():
    plot = Plot()
    plot.apply_theme({"min_border_left": 3, "outline_line_color": "red"})
    ours = bf.query_properties_with_values(plot, lambda d: d.serialized, include_defaults=False)
    assert ours["min_border_left"] == 3 and ours["outline_line_color"] == "red"
    theirs = bf.ORIGINAL["query_properties_with_values"](
        plot, lambda d: d.serialized, include_defaults=False
    )
    assert list(ours) == list(theirs)


def test_an_unchecked_bokeh_or_the_switch_leaves_bokeh_alone(bokeh_own, monkeypatch, caplog):
    monkeypatch.setattr(bf.bokeh, "__version__", "9.9.9")
    monkeypatch.setattr(bf, "_warned", [])
    assert bf.install() is False and not bf.installed()
    assert "9.9.9" in caplog.text
    assert HasProps.query_properties_with_values is bf.ORIGINAL["query_properties_with_values"]
    monkeypatch.setattr(bf.bokeh, "__version__", bf.CHECKED[0])
    monkeypatch.setenv("MUSCLE_DASHBOARD_BOKEH_FIXES", "0")
    assert bf.install() is False and not bf.installed()
    monkeypatch.delenv("MUSCLE_DASHBOARD_BOKEH_FIXES")
    assert bf.install() is True and bf.installed()


def test_the_browser_fix_is_added_to_the_page_unless_switched_off(monkeypatch):
    from bokeh.models import CustomJS
    from muscle_dashboard import bokehjs_fixes

    def ready(doc: Document) -> list[dict]:  # the page's document_ready callbacks, as sent
        callbacks = doc.to_json().content.get("callbacks", {"entries": []})
        entries = dict(callbacks["entries"])
        return entries.get("document_ready", [])

    doc = Document()
    assert bokehjs_fixes.install(doc)
    (callback,) = ready(doc)
    assert callback["name"] == CustomJS.__name__
    assert "InlineStyleSheet" in callback["attributes"]["code"]
    assert "_get_css_value" in callback["attributes"]["code"]  # the second fix
    assert "_metrics_changed" in callback["attributes"]["code"]  # the colour bar's
    assert "_render_items" in callback["attributes"]["code"]  # the legend's
    # the browser applies it only to the BokehJS it was checked on: this Bokeh's
    assert callback["attributes"]["args"]["entries"] == [("checked", list(bokehjs_fixes.CHECKED))]
    assert bokeh.__version__ in bokehjs_fixes.CHECKED

    monkeypatch.setenv("MUSCLE_DASHBOARD_BOKEH_FIXES", "0")
    off = Document()
    assert not bokehjs_fixes.install(off)
    assert ready(off) == []
