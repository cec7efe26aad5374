"""In-process tests of the dashboard: the app's package is importable from app/."""

import sys
from pathlib import Path

import pytest

APP = Path(__file__).resolve().parents[2] / "app"
if str(APP) not in sys.path:
    sys.path.insert(0, str(APP))


@pytest.fixture
def document():
    from bokeh.document import Document

    return Document()


@pytest.fixture
def dashboard(document):
    """A synchronous dashboard (no thread pool) rendered into a Bokeh document."""
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    dash = Dashboard(executor=None)
    # in the document, as served: updates then go through pn.io.hold and Bokeh's freeze
    document.add_root(pn.Column(*dash.sidebar(), *dash.main()).get_root(document))
    yield dash
    dash.release()  # as when a served session ends
