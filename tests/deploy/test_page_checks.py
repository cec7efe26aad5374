"""Pages after a server's first are built without Bokeh's property checks
(muscle_dashboard.server.property_checks); what the browser pulls is the same page.

Bokeh 3.9 serialises a data spec by checking which type it matches, and with the checks
off every field reads as a value ({"type": "value", "value": {"field": ...}}): the
page is built without them, never sent without them (docs/upstream-bokeh-validate-dataspec.md).
"""

import asyncio
import collections
import json

import pytest
from harness import BokehSession, LabServer

pytestmark = pytest.mark.slow

SPECS = ("field", "value", "expr")


def _pulled(server: LabServer, pages: int) -> list[tuple[list, collections.Counter]]:
    """Per page opened (one after another): every data spec the pulled document holds, as
    (model, attribute, kind, field or value), and its models by kind."""

    async def run() -> list[tuple[list, collections.Counter]]:
        out = []
        for _ in range(pages):
            s = BokehSession(server.base_url)
            await s.open()
            await s.close()
            specs = sorted(
                (m["name"], attr, v["type"], json.dumps(v.get("field", v.get("value"))))
                for m in s.models.values()
                for attr, v in m["attributes"].items()
                if isinstance(v, dict) and v.get("type") in SPECS
            )
            out.append((specs, collections.Counter(m["name"] for m in s.models.values())))
        return out

    return asyncio.run(run())


def test_a_later_page_built_without_the_checks_pulls_the_same_document():
    checked_server = LabServer(env={"MUSCLE_DASHBOARD_VALIDATE": "1"})
    server = LabServer()
    try:
        with checked_server:
            checked = _pulled(checked_server, 2)
        with server:
            first, later = _pulled(server, 2)
    finally:
        checked_server.cleanup()
        server.cleanup()
    specs, kinds = later
    assert sum(1 for s in specs if s[2] == "field") >= 20  # the figures' columns
    assert not [s for s in specs if s[2] == "value" and '"field"' in s[3]]
    assert kinds["Plot"] >= 3 and kinds["GlyphRenderer"] >= 10
    assert later == checked[1] == first == checked[0]
