"""app/muscle_dashboard/panel_fixes.py: a message queued while Panel writes the page's
previous one is sent. The race is played with Panel's own queueing functions and a
socket whose writes finish when the test says so."""

import asyncio

import panel.io.document as panel_document
import pytest
from bokeh.document import Document
from bokeh.document.events import ModelChangedEvent
from bokeh.models import Div
from bokeh.protocol import Protocol
from muscle_dashboard import panel_fixes


class Socket:
    """Not Tornado's: Panel writes it with ``send`` (its Django path), one future a frame."""

    def __init__(self) -> None:
        self.frames: list[str] = []
        self.pending: list[asyncio.Future] = []

    def send(self, text_data: str | None = None, binary_data: bytes | None = None):
        self.frames.append(text_data)
        future = asyncio.get_running_loop().create_future()
        self.pending.append(future)
        return future

    def finish_writes(self) -> None:
        for future in self.pending:
            if not future.done():
                future.set_result(None)


class Connection:
    def __init__(self) -> None:
        self._socket = Socket()
        self.protocol = Protocol()


def _texts_sent(socket: Socket) -> list[str]:
    import json

    texts = []
    for frame in socket.frames:
        content = json.loads(frame)
        for event in content.get("events", []) if isinstance(content, dict) else []:
            texts.append(event.get("new"))
    return texts


async def _race() -> list[str]:
    doc = Document()
    div = Div(text="")
    doc.add_root(div)
    conn = Connection()

    def queue(text: str) -> None:
        event = ModelChangedEvent(doc, div, "text", text)
        panel_document.schedule_write_events(doc, [conn], [event])

    async def turns(n: int = 5) -> None:
        for _ in range(n):
            await asyncio.sleep(0)

    queue("first")  # its task writes it, then awaits the writes
    await turns()
    assert _texts_sent(conn._socket) == ["first"]
    # the writes finish (the task resumes on the next turn) and, before that turn, a
    # change of the page queues a second message: its task starts after the first
    # task's end, as on the server
    conn._socket.finish_writes()
    queue("second")
    await turns(20)
    conn._socket.finish_writes()
    await turns(20)
    panel_document._WRITE_MSGS.pop(doc, None)
    panel_document._WRITE_BLOCK.pop(doc, None)
    return _texts_sent(conn._socket)


@pytest.fixture
def fixed():
    was = panel_fixes.installed()
    assert panel_fixes.install(), "this Panel is not one the fix was checked on"
    yield
    if not was:
        panel_fixes.uninstall()


def test_a_message_queued_during_a_write_is_sent(fixed):
    assert asyncio.run(_race()) == ["first", "second"]


def test_panel_alone_leaves_it_queued():
    """The race as Panel 1.9.4 has it: if this starts failing, Panel has fixed it and the
    fix may go (docs/upstream-panel-stranded-writes.md)."""
    was = panel_fixes.installed()
    panel_fixes.uninstall()
    try:
        assert asyncio.run(_race()) == ["first"]
    finally:
        if was:
            panel_fixes.install()
